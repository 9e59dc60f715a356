"""What a reader takes from a recording at most: chunk and message sizes, JSON depth.

Why: a recording holds what peers sent, and an MCAP file is anyone's. A 66 KB zstd chunk
can claim (and hold) one 2 GiB message; a JSON payload nested 100,000 deep parses but
cannot be serialised again (Python's encoder recurses). Every reader goes through these
checks before it decompresses or decodes, so one hostile message costs a count, never
the file: a chunk over `MAX_CHUNK_BYTES` uncompressed is skipped without inflating it,
a message over `MAX_MESSAGE_BYTES` or a JSON message deeper than `MAX_DEPTH` is skipped
and counted. The limits are far above what the fleet writes (1 MiB chunks, 1 MiB
payloads, the contract's 32 levels of free-form objects inside a few levels of message).
"""

from __future__ import annotations

import io
import re
from itertools import accumulate

MAX_CHUNK_BYTES = 128 << 20  # a chunk's records, uncompressed
MAX_MESSAGE_BYTES = 64 << 20  # one message's data
MAX_DEPTH = 128  # JSON nesting a reader decodes (far below the encoder's recursion limit)
MAX_HELD_BYTES = 256 << 20  # message bytes a reader holds back to put messages in time order

_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")
_STEP = [0] * 256
for _b in b"[{":
    _STEP[_b] = 1
for _b in b"]}":
    _STEP[_b] = -1


class TooLarge(ValueError):
    """Data that would decompress past a bound."""


def json_bytes_depth(data: bytes) -> int:
    """The deepest bracket nesting of JSON text, strings aside (no parsing, no recursion)."""
    brackets = _STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    return max(accumulate(map(_STEP.__getitem__, brackets)), default=0)


def too_deep(data: bytes, limit: int = MAX_DEPTH) -> bool:
    """True when JSON text nests deeper than `limit`; two C-speed counts for most messages."""
    if data.count(b"[") + data.count(b"{") <= limit:
        return False
    return json_bytes_depth(data) > limit


def unreadable(data: bytes, json: bool) -> str | None:
    """Why a message is skipped (its size, or its depth for JSON), or None to read it."""
    if len(data) > MAX_MESSAGE_BYTES:
        return "too-large"
    if json and too_deep(data):
        return "too-deep"
    return None


def decompress(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's records, inflated to at most its declared `size` (TooLarge past it, or
    past MAX_CHUNK_BYTES): memory is what the chunk claims, and a claim is checked."""
    if size > MAX_CHUNK_BYTES:
        raise TooLarge(f"chunk claims {size} bytes uncompressed")
    if compression == "zstd":
        import zstandard

        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True) as reader:
            out = bytearray()
            while len(out) <= size:
                piece = reader.read(min(size + 1 - len(out), 1 << 20) or 1)
                if not piece:
                    break
                out += piece
        result = bytes(out)
    elif compression == "lz4":
        import lz4.frame

        result = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    elif compression == "":
        result = data
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(result) > size:
        raise TooLarge(f"chunk inflates past the {size} bytes it claims")
    return result
