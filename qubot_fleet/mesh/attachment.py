"""rmw_zenoh's sample attachment: sequence number, source timestamp and publisher GID.

Why zenoh's own serializer: rmw_zenoh writes the attachment with zenoh-ext's
(`zenoh::ext::Serializer`: an int64, an int64, then the 16-byte GID as a
length-prefixed byte sequence), so the same library on this side writes the same bytes.
Older rmw_zenoh releases (zenoh-c 1.0) put each value after its name
("sequence_number", "source_timestamp", "source_gid"); `decode` reads both.
"""

from __future__ import annotations

from dataclasses import dataclass

from zenoh import ZBytes
from zenoh.ext import Int64, ZDeserializeError, z_deserialize, z_serialize

__all__ = ["Attachment", "AttachmentError", "decode", "encode"]

GID_BYTES = 16


class AttachmentError(ValueError):
    """An attachment that is not rmw_zenoh's."""


@dataclass(frozen=True)
class Attachment:
    sequence_number: int
    source_timestamp_ns: int
    source_gid: bytes


def encode(sequence_number: int, source_timestamp_ns: int, source_gid: bytes) -> bytes:
    if len(source_gid) != GID_BYTES:
        raise ValueError(f"a GID has {GID_BYTES} bytes, got {len(source_gid)}")
    return bytes(z_serialize((Int64(sequence_number), Int64(source_timestamp_ns), source_gid)).to_bytes())


def decode(raw: bytes) -> Attachment:
    for shape in (tuple[str, Int64, str, Int64, str, bytes], tuple[Int64, Int64, bytes]):
        try:
            values = z_deserialize(shape, ZBytes(raw))
        except (ZDeserializeError, ValueError, TypeError):
            continue
        numbers = [v for v in values if isinstance(v, int)]
        gid = values[-1]
        if len(numbers) == 2 and isinstance(gid, bytes) and len(gid) == GID_BYTES:
            return Attachment(int(numbers[0]), int(numbers[1]), gid)
    raise AttachmentError(f"not an rmw_zenoh attachment ({len(raw)} bytes)")
