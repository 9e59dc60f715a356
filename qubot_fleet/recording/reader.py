"""Reading recordings, ours and anyone's, as a stream (zenoh-free).

A finished file is read through its summary and chunk indexes with the `mcap` reader
(log-time order, only the chunks a filter needs); a file without a summary (unfinished,
cut, or written without one) is scanned record by record, with a small re-ordering
window, so both give messages in log-time order and neither loads the file.
Every failure to open is a `ReplayError` with one line naming the file and the problem.
Both paths read within `bounds`: a chunk is inflated only up to its limit, a message too
large or a JSON message too deep is skipped, and `Recording.skipped` counts what was
left out and why, so one hostile message never makes the rest of a file unreadable.
"""

from __future__ import annotations

import heapq
import io
import os
import re
import struct
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, ChunkIndex, McapRecord, Message, Metadata, Schema
from mcap.summary import Summary

from qubot_fleet.recording import bounds
from qubot_fleet.recording.expand import Expander
from qubot_fleet.recording.items import ChannelInfo, Item, channel_info
from qubot_fleet.recording.scan import MAGIC, ChunkStart, ScanEnd, Scanner, chunk_records

REORDER_WINDOW = 50_000  # most messages held back to put a linear scan into log-time order


class ReplayError(ValueError):
    """A recording that cannot be read; the text is one line for the user."""


TopicFilter = Callable[[ChannelInfo], bool]


def topic_filter(pattern: str | None) -> TopicFilter | None:
    """`--topics REGEX`: a channel passes when the regex matches anywhere in its topic."""
    if not pattern:
        return None
    try:
        rx = re.compile(pattern)
    except re.error as exc:
        raise ReplayError(f"invalid --topics regex {pattern!r}: {exc}") from None
    return lambda ch: rx.search(ch.topic) is not None


class Recording:
    """An open MCAP file. Use as a context manager; every method streams."""

    def __init__(self, path: str) -> None:
        self.path = str(path)
        if not os.path.exists(self.path):
            raise ReplayError(f"{self.path}: no such file")
        if os.path.isdir(self.path):
            raise ReplayError(f"{self.path}: is a directory, not an MCAP file")
        try:
            self._f = open(self.path, "rb")
        except OSError as exc:
            raise ReplayError(f"{self.path}: cannot open ({exc.strerror or exc})") from None
        self.size = os.fstat(self._f.fileno()).st_size
        if self.size == 0:
            self.close()
            raise ReplayError(f"{self.path}: empty file, not an MCAP recording")
        if self._f.read(8) != MAGIC:
            self.close()
            raise ReplayError(f"{self.path}: not an MCAP file (it does not start with the MCAP magic)")
        head = self._f.read(9)
        if len(head) < 9 or head[0] != 0x01:
            self.close()
            raise ReplayError(f"{self.path}: not an MCAP file (no header record after the magic)")
        if int.from_bytes(head[1:], "little") > self.size - 17:
            self.close()
            raise ReplayError(f"{self.path}: damaged MCAP file (its header record runs past the end of the file)")
        self.skipped: Counter[str] = Counter()  # what a read left out, by reason (bounds.py)
        self.summary: Summary | None = None
        self.complete = False
        self._seeking: SeekingReader | None = None
        self._read_summary()
        self.scan_end: ScanEnd | None = None
        self.scanned_end_ns = 0  # the latest log time a linear scan has passed, any channel

    def _read_summary(self) -> None:
        if self.size < 8 + 9 + 20 + 8:
            return
        self._f.seek(-8, io.SEEK_END)
        if self._f.read(8) != MAGIC:
            return
        self._f.seek(-(8 + 29), io.SEEK_END)
        head = self._f.read(1)
        if head != bytes([0x02]):
            return
        try:
            self._f.seek(0)  # SeekingReader checks the magic where the stream stands
            reader = SeekingReader(self._f)
            self.summary = reader.get_summary()
            self.complete = True
            self._seeking = reader
        except Exception:  # a footer that does not hold up: read it like an unfinished file
            self.summary = None
            self._seeking = None

    @property
    def indexed(self) -> bool:
        """Chunk indexes and the channels they refer to: what reading through the index needs."""
        return self.summary is not None and bool(self.summary.chunk_indexes) and bool(self.summary.channels)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- what is in it -------------------------------------------------------------

    def header_library(self) -> str:
        self._f.seek(8)
        scanner = Scanner(self._f, self.size)
        for record in scanner.records():
            return getattr(record, "library", "")
        return ""

    def channels(self) -> list[ChannelInfo] | None:
        """All channels from the summary, or None when the file must be scanned to know."""
        if self.summary is None or not self.summary.channels:  # a summary may leave them out
            return None
        return [channel_info(ch, self.summary.schemas.get(ch.schema_id)) for ch in self.summary.channels.values()]

    def metadata(self) -> Iterator[tuple[str, dict[str, str]]]:
        if self._seeking is not None and self.summary is not None and self.summary.metadata_indexes:
            for md in self._seeking.iter_metadata():
                yield md.name, dict(md.metadata)
            return
        for record in self._scan():
            if isinstance(record, Metadata):
                yield record.name, dict(record.metadata)

    def attachments(self) -> Iterator[tuple[str, str, int, bytes]]:
        """(name, media type, log time, data), one at a time."""
        if self._seeking is not None and self.summary is not None and self.summary.attachment_indexes:
            for att in self._seeking.iter_attachments():
                yield att.name, att.media_type, att.log_time, bytes(att.data)
            return
        for record in self._scan(attachments=True):
            if isinstance(record, Attachment):
                yield record.name, record.media_type, record.log_time, bytes(record.data)

    def _scan(self, attachments: bool = False, chunk_marks: bool = False) -> Iterator[McapRecord | ChunkStart]:
        scanner = Scanner(self._f, self.size, attachments=attachments, chunk_marks=chunk_marks)
        self.scan_end = scanner.end
        return scanner.records()

    # ---- messages --------------------------------------------------------------------

    def messages(
        self,
        topics: TopicFilter | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        ordered: bool = True,
        expand: bool = True,
    ) -> Iterator[Item]:
        """Messages with start_ns <= log_time < end_ns on channels passing `topics`.

        A linear scan is the fastest way through a file, and it is exact when the chunks
        start in time order (what our recorder writes); a finished file whose chunks do not
        (or a read that starts late, which the index lets us seek to) goes through the
        `mcap` reader's index instead.

        A family channel (one channel for many keys, `layout` in its metadata) is expanded
        here: each message comes out on a channel of its own key, as if it had one (unless
        `expand` is False: then each comes out on the channel it was written on, as a player
        serving the file's own channels wants)."""
        expander = Expander()
        inner: TopicFilter | None = None
        if topics is not None:
            wanted = topics
            inner = lambda c: bool(c.metadata.get("layout")) or wanted(c)  # noqa: E731
        for item in self._raw_messages(inner, start_ns, end_ns, ordered=ordered):
            why = bounds.unreadable(item.data, item.channel.json)
            if why is not None:
                self.skipped[f"message {why}"] += 1
                continue
            if expand and item.channel.metadata.get("layout"):
                item = expander.expand(item)
                if topics is not None and not topics(item.channel):
                    continue
            yield item

    def _raw_messages(
        self,
        topics: TopicFilter | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        ordered: bool = True,
    ) -> Iterator[Item]:
        if self.indexed and self._seeking is not None and (start_ns is not None or not self._chunks_in_order()):
            yield from self._indexed_messages(topics, start_ns, end_ns)
            return
        yield from self._scanned_messages(topics, start_ns, end_ns, ordered)

    def _chunks_in_order(self) -> bool:
        if self.summary is None:  # no summary, no chunk index: nothing out of order
            return True
        starts = [c.message_start_time for c in sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)]
        return all(a <= b for a, b in zip(starts, starts[1:]))

    def _indexed_messages(self, topics: TopicFilter | None, start_ns: int | None, end_ns: int | None) -> Iterator[Item]:
        """Through the chunk index, chunk by chunk in start-time order, merged in a heap:
        our own loop (not the `mcap` reader's) so each chunk is inflated within bounds."""
        if self.summary is None:
            yield from self._scanned_messages(topics, start_ns, end_ns, True)
            return
        infos = {ch.id: ch for ch in self.channels() or []}
        wanted = None if topics is None else {cid for cid, ch in infos.items() if topics(ch)}
        if wanted is not None and not wanted:
            return
        chunks = sorted(self.summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        chunks = [
            c
            for c in chunks
            if (start_ns is None or c.message_end_time >= start_ns)
            and (end_ns is None or c.message_start_time < end_ns)
            and (wanted is None or not c.message_index_offsets or wanted & set(c.message_index_offsets))
        ]
        heap: list[tuple[int, int, Item]] = []
        counter = 0
        for i, index in enumerate(chunks):
            for record in self._chunk_at(index):
                if not isinstance(record, Message) or (wanted is not None and record.channel_id not in wanted):
                    continue
                if (start_ns is not None and record.log_time < start_ns) or (
                    end_ns is not None and record.log_time >= end_ns
                ):
                    continue
                info = infos.get(record.channel_id)
                if info is None:
                    self.skipped["message on an unknown channel"] += 1
                    continue
                item = Item(info, record.log_time, record.publish_time, record.sequence, bytes(record.data))
                heapq.heappush(heap, (item.log_time, counter, item))
                counter += 1
            upto = chunks[i + 1].message_start_time if i + 1 < len(chunks) else None
            while heap and (upto is None or heap[0][0] <= upto):
                yield heapq.heappop(heap)[2]

    def _chunk_at(self, index: ChunkIndex) -> list[McapRecord]:
        """The records of the chunk an index entry points at; [] (counted) when it cannot be read."""
        if index.uncompressed_size > bounds.MAX_CHUNK_BYTES or index.chunk_length > bounds.MAX_CHUNK_BYTES:
            self.skipped["chunk too large"] += 1
            return []
        try:
            self._f.seek(index.chunk_start_offset)
            head = self._f.read(9)
            opcode, length = struct.unpack("<BQ", head)
            if opcode != Opcode.CHUNK or length > bounds.MAX_CHUNK_BYTES:
                raise ValueError(f"no chunk at byte {index.chunk_start_offset}")
            chunk = Chunk.read(ReadDataStream(io.BytesIO(self._f.read(length))))
            return chunk_records(chunk, validate_crc=True)
        except bounds.TooLarge:
            self.skipped["chunk too large"] += 1
        except Exception:  # a damaged chunk costs its own messages only
            self.skipped["chunk damaged"] += 1
        return []

    def _scanned_messages(
        self, topics: TopicFilter | None, start_ns: int | None, end_ns: int | None, ordered: bool
    ) -> Iterator[Item]:
        schemas: dict[int, Schema] = {}
        infos: dict[int, ChannelInfo] = {}
        heap: list[tuple[int, int, Item]] = []
        counter = held = 0
        for record in self._scan(chunk_marks=True):
            if isinstance(record, Message):
                if record.log_time > self.scanned_end_ns:
                    self.scanned_end_ns = record.log_time
                info = infos.get(record.channel_id)
                if info is None:
                    info = ChannelInfo(record.channel_id, f"<channel {record.channel_id}>", "", "", "", {})
                if topics is not None and not topics(info):
                    continue
                if (start_ns is not None and record.log_time < start_ns) or (
                    end_ns is not None and record.log_time >= end_ns
                ):
                    continue
                item = Item(info, record.log_time, record.publish_time, record.sequence, bytes(record.data))
                if not ordered:
                    yield item
                    continue
                heapq.heappush(heap, (item.log_time, counter, item))
                counter += 1
                held += len(item.data)
                while heap and (len(heap) > REORDER_WINDOW or held > bounds.MAX_HELD_BYTES):
                    out = heapq.heappop(heap)[2]
                    held -= len(out.data)
                    yield out
            elif isinstance(record, ChunkStart):
                # Nothing after this point is older than the chunk's start (chunks in order).
                while heap and heap[0][0] <= record.message_start_time:
                    out = heapq.heappop(heap)[2]
                    held -= len(out.data)
                    yield out
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                infos[record.id] = channel_info(record, schemas.get(record.schema_id))
        while heap:
            yield heapq.heappop(heap)[2]

    def skipped_line(self) -> str | None:
        """What reading left out, in one line (None when nothing was)."""
        counts = Counter(self.skipped)
        end = self.scan_end
        if end is not None and end.bad_chunks:
            counts["chunk damaged or too large"] += end.bad_chunks
        if not counts:
            return None
        return "skipped: " + ", ".join(f"{n} {why}" for why, n in sorted(counts.items()))

    def first_log_time(self) -> int | None:
        if self.summary is not None and self.summary.statistics is not None and self.summary.statistics.message_count:
            return self.summary.statistics.message_start_time
        for item in self.messages(ordered=True):
            return item.log_time
        return None


def open_recording(path: str) -> Recording:
    return Recording(path)


__all__ = ["ChannelInfo", "Item", "Recording", "ReplayError", "open_recording", "reading", "topic_filter"]


@contextmanager
def reading(path: str) -> Iterator[None]:
    """Anything that goes wrong while reading `path` becomes one `ReplayError` line."""
    try:
        yield
    except ReplayError:
        raise
    except BrokenPipeError:
        raise
    except Exception as exc:  # the boundary: a damaged file must never end in a traceback
        raise ReplayError(f"{path}: unreadable MCAP data ({type(exc).__name__}: {exc})") from None
