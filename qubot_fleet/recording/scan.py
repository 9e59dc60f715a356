"""A record-by-record MCAP scanner that survives unfinished, truncated and damaged files.

Why our own loop and not `mcap.stream_reader.StreamReader`: that reader raises on the
first short read, and cannot say where a file was cut or go past a damaged chunk. This
one reads one record at a time (opcode, length, body), so it knows exactly where the
good data ends; a chunk that fails its CRC or does not decompress is skipped and
counted; a chunk cut short is decompressed as far as it goes and its whole records are
salvaged. Memory stays at one record (one chunk) at a time, and a chunk is inflated
only up to `bounds.MAX_CHUNK_BYTES` (a zstd bomb is a skipped chunk, not 2 GiB of memory).
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)

from qubot_fleet.recording import bounds

MAGIC = b"\x89MCAP0\r\n"
_PARSERS: dict[int, Callable[[ReadDataStream], McapRecord]] = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.METADATA: Metadata.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.DATA_END: DataEnd.read,
}
# Summary-section records a message scan has no use for: skipped without parsing.
_DATA_OPCODES = {Opcode.CHUNK, Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA, Opcode.ATTACHMENT}
_SKIPPED = {
    Opcode.MESSAGE_INDEX,
    Opcode.CHUNK_INDEX,
    Opcode.ATTACHMENT_INDEX,
    Opcode.METADATA_INDEX,
    Opcode.STATISTICS,
    Opcode.SUMMARY_OFFSET,
}


@dataclass(frozen=True)
class ChunkStart:
    """Yielded before a chunk's records: no later message in a time-ordered file is older."""

    message_start_time: int
    message_end_time: int


@dataclass
class ScanEnd:
    """How the scan ended. `state`: complete (footer and magic), eof (clean record boundary,
    no footer: an unfinished file), truncated (a record cut short), corrupt (garbage)."""

    state: str = "eof"
    offset: int = 0
    detail: str = ""
    lost_bytes: int = 0
    bad_chunks: int = 0
    salvaged: int = 0
    data_complete: bool = False  # the data section ended with its DataEnd record
    partial_opcode: int | None = None  # the record cut short, if any
    notes: list[str] = field(default_factory=list)

    @property
    def lost(self) -> bool:
        if self.bad_chunks > 0:
            return True
        if self.data_complete:
            return False
        if self.state == "truncated":
            # a cut index costs nothing; a cut chunk, message or definition costs data
            return self.partial_opcode is None or self.partial_opcode in _DATA_OPCODES
        return self.state == "corrupt"

    def describe(self) -> str:
        parts = {
            "complete": "complete (footer present)",
            "eof": f"unfinished: no footer, ends cleanly at byte {self.offset}",
            "truncated": f"cut at byte {self.offset}: {self.detail}"
            + ("" if self.lost else " (an index only: no message lost)"),
            "corrupt": f"damaged at byte {self.offset}: {self.detail}",
        }
        text = parts.get(self.state, self.state)
        if self.data_complete and self.state in ("truncated", "corrupt"):
            text = f"all data present; the summary after it is {'cut' if self.state == 'truncated' else 'damaged'} at byte {self.offset}"
        if self.salvaged:
            text += f"; {self.salvaged} messages salvaged from the cut chunk"
        if self.bad_chunks:
            text += f"; {self.bad_chunks} damaged chunk(s) skipped"
        return text


def _parse(opcode: int, body: bytes) -> McapRecord | None:
    if opcode == Opcode.MESSAGE:
        return Message.read(ReadDataStream(io.BytesIO(body)), len(body))
    parser = _PARSERS.get(opcode)
    if parser is None:
        return None
    return parser(ReadDataStream(io.BytesIO(body)))


def _inner_records(data: bytes) -> Iterator[McapRecord]:
    """Whole records in (possibly cut) uncompressed chunk data; stops at the first partial one."""
    pos, n = 0, len(data)
    while pos + 9 <= n:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if pos + 9 + length > n:
            return
        try:
            record = _parse(opcode, data[pos + 9 : pos + 9 + length])
        except Exception:
            return
        if record is not None:
            yield record
        pos += 9 + length


def chunk_records(chunk: Chunk, validate_crc: bool) -> list[McapRecord]:
    """A chunk's records, inflated within `bounds` (TooLarge before inflating a bomb)."""
    data = bounds.decompress(chunk.compression, bytes(chunk.data), chunk.uncompressed_size)
    if validate_crc and chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise McapError(f"chunk CRC mismatch (expected {chunk.uncompressed_crc}, got {zlib.crc32(data)})")
    return list(_inner_records(data))


def _salvage_chunk(body: bytes) -> list[McapRecord]:
    """The records of a chunk whose end is missing: decompress what is there (within
    `bounds`), keep whole records."""
    try:
        pos = 8 + 8 + 8 + 4
        (clen,) = struct.unpack_from("<I", body, pos)
        compression = body[pos + 4 : pos + 4 + clen].decode()
        pos += 4 + clen + 8
        raw = _inflate_cut(compression, body[pos:])
    except Exception:
        return []
    return list(_inner_records(raw))


def _inflate_cut(compression: str, data: bytes) -> bytes:
    """As much of a cut compressed stream as inflates, at most MAX_CHUNK_BYTES."""
    limit = bounds.MAX_CHUNK_BYTES
    if compression == "zstd":
        import zstandard

        out = bytearray()
        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data))
        try:
            while len(out) <= limit:
                piece = reader.read(1 << 20)
                if not piece:
                    break
                out += piece
        except zstandard.ZstdError:  # the cut: keep what came before it
            pass
        return bytes(out[:limit])
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit))
    return data if compression == "" else b""


class Scanner:
    """Yields Header, Schema, Channel, Message, Metadata (and Attachment if asked) records
    in file order. After the iteration, `end` says how the file ended."""

    def __init__(
        self,
        stream: IO[bytes],
        size: int,
        *,
        attachments: bool = False,
        validate_crcs: bool = True,
        chunk_marks: bool = False,
    ) -> None:
        self._marks = chunk_marks
        self._f = stream
        self._size = size
        self._attachments = attachments
        self._validate = validate_crcs
        self.end = ScanEnd()

    def records(self) -> Iterator[McapRecord | ChunkStart]:
        f, size, end = self._f, self._size, self.end
        f.seek(0)
        if f.read(8) != MAGIC:
            raise McapError("not an MCAP file (bad magic)")
        offset = 8
        in_summary = False
        while True:
            # never past `size`: a file still being written has grown since it was measured
            head = f.read(min(9, max(0, size - offset)))
            if not head:
                end.state, end.offset = "eof", offset
                return
            if len(head) < 9:
                end.state, end.offset, end.lost_bytes = "truncated", offset, len(head)
                end.partial_opcode = head[0]
                end.detail = f"a record header of {len(head)} of 9 bytes"
                return
            opcode, length = struct.unpack("<BQ", head)
            if opcode == 0:  # 0x00 is never a record; 0x80-0xFF are private ones, skipped
                end.state, end.offset, end.detail = "corrupt", offset, f"invalid opcode 0x{opcode:02x}"
                end.lost_bytes = size - offset
                return
            left = size - offset - 9
            if length > left:
                end.state, end.offset, end.lost_bytes = "truncated", offset, 9 + left
                end.partial_opcode = opcode
                name = Opcode(opcode).name.lower() if opcode in Opcode._value2member_map_ else f"0x{opcode:02x}"
                end.detail = f"a {name} record of {length} bytes has only {left}"
                if opcode == Opcode.CHUNK:
                    salvaged = _salvage_chunk(f.read(left))
                    end.salvaged = sum(isinstance(r, Message) for r in salvaged)
                    yield from salvaged
                return
            skip = opcode in _SKIPPED or (opcode == Opcode.ATTACHMENT and not self._attachments)
            if opcode in (Opcode.CHUNK, Opcode.MESSAGE) and length > bounds.MAX_CHUNK_BYTES:
                end.bad_chunks += 1  # never read into memory: more than any reader takes
                end.notes.append(f"{Opcode(opcode).name.lower()} of {length} bytes at byte {offset} skipped")
                skip = True
            if skip or (in_summary and opcode != Opcode.FOOTER):
                f.seek(length, io.SEEK_CUR)
                offset += 9 + length
                continue
            body = f.read(length)
            try:
                record = _parse(opcode, body)
            except Exception as exc:
                end.state, end.offset, end.detail = "corrupt", offset, f"unreadable record ({exc})"
                end.lost_bytes = size - offset
                return
            offset += 9 + length
            if isinstance(record, Chunk):
                try:
                    inner = chunk_records(record, self._validate)
                except Exception as exc:
                    end.bad_chunks += 1
                    end.notes.append(f"chunk at byte {offset - 9 - length} skipped: {exc}")
                    continue
                if self._marks:
                    yield ChunkStart(record.message_start_time, record.message_end_time)
                yield from inner
            elif isinstance(record, Footer):
                end.state, end.offset = "complete", offset
                return
            elif isinstance(record, DataEnd):
                in_summary = True  # schemas and channels repeat there; nothing new to read
                end.data_complete = True
            elif record is not None:
                yield record
