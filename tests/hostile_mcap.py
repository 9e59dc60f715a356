"""Hand-built MCAP files with a zstd bomb: one chunk of a few KB that inflates to one
huge message, between two good chunks. Written record by record (never holding the
bomb's plain bytes), with or without a summary, so both of a reader's paths meet it.
"""

from __future__ import annotations

import struct
from pathlib import Path

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Schema,
    Statistics,
)
from mcap.writer import MCAP0_MAGIC

T0 = 1_800_000_000_000_000_000


def _records(*records: object) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)  # type: ignore[attr-defined]
    return builder.end()


def _good_chunk(seq: int, t: int) -> Chunk:
    inner = _records(Message(channel_id=1, sequence=seq, log_time=t, publish_time=t, data=b'{"n":%d}' % seq))
    data = zstandard.ZstdCompressor().compress(inner)
    return _chunk(t, len(inner), data)


def _chunk(t: int, size: int, data: bytes) -> Chunk:
    return Chunk(
        compression="zstd",
        data=data,
        message_start_time=t,
        message_end_time=t,
        uncompressed_crc=0,
        uncompressed_size=size,
    )


def _bomb_chunk(size: int, t: int, claim: int | None) -> Chunk:
    """A chunk holding one message of `size` zero bytes, compressed piece by piece."""
    head = struct.pack("<BQHIQQ", 0x05, 2 + 4 + 8 + 8 + size, 1, 99, t, t)
    comp = zstandard.ZstdCompressor(level=3).compressobj(size=len(head) + size)
    out = [comp.compress(head)]
    piece = bytes(16 << 20)
    left = size
    while left:
        n = min(left, len(piece))
        out.append(comp.compress(piece[:n]))
        left -= n
    out.append(comp.flush())
    return _chunk(t, len(head) + size if claim is None else claim, b"".join(out))


def write_bomb(path: Path, size: int = 1 << 30, summary: bool = True, claim: int | None = None) -> int:
    """Good message 0, the bomb, good message 2; returns the file's size."""
    schema = Schema(id=1, name="n", encoding="jsonschema", data=b"{}")
    channel = Channel(id=1, topic="/n", message_encoding="json", schema_id=1, metadata={})
    data = bytearray(MCAP0_MAGIC)
    data += _records(Header(profile="", library="hostile"), schema, channel)
    chunks = []
    for chunk in [_good_chunk(0, T0), _bomb_chunk(size, T0 + 1, claim), _good_chunk(2, T0 + 2)]:
        offset = len(data)
        body = _records(chunk)
        data += body
        chunks.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=offset,
                chunk_length=len(body),
                message_index_offsets={},
                message_index_length=0,
                compression="zstd",
                compressed_size=len(chunk.data),
                uncompressed_size=chunk.uncompressed_size,
            )
        )
    if summary:
        data += _records(DataEnd(0))
        start = len(data)
        stats = Statistics(
            message_count=3,
            schema_count=1,
            channel_count=1,
            attachment_count=0,
            metadata_count=0,
            chunk_count=3,
            message_start_time=T0,
            message_end_time=T0 + 2,
            channel_message_counts={1: 3},
        )
        data += _records(schema, channel, stats, *chunks, Footer(start, 0, 0))
        data += MCAP0_MAGIC
    path.write_bytes(bytes(data))
    return len(data)
