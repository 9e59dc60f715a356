"""`replay recover`: an unfinished, cut or damaged recording rewritten as a valid file.

Everything the scanner can read is copied: schemas, channels (with their metadata),
messages, metadata records and attachments; the new file gets a fresh summary and
indexes, so every reader (and Foxglove) opens it. The report says what was lost. A
message no reader would take (`bounds`: too large, JSON too deep) is left out and
counted, and the copy is read back in full before it replaces anything: a recovered
file that does not read is an error, never "nothing lost".
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from qubot_fleet.recording import bounds
from qubot_fleet.recording.reader import Recording, ReplayError
from qubot_fleet.recording.scan import ScanEnd, Scanner


@dataclass
class RecoverResult:
    messages: int
    channels: int
    metadata: int
    attachments: int
    orphans: int  # messages whose channel definition was lost: kept raw on /lost-channel-<id>
    end: ScanEnd
    unreadable: int = 0  # messages left out: no reader takes them (bounds.py)

    @property
    def lost(self) -> bool:
        return self.end.lost or self.orphans > 0 or self.unreadable > 0

    def describe(self, src: str, dst: str) -> str:
        head = (
            f"recovered {self.messages} messages on {self.channels} channels, "
            f"{self.metadata} metadata, {self.attachments} attachments from {src} into {dst}"
        )
        if self.lost:
            what = self.end.describe() if self.end.lost else "input complete"
            orphan = f"; {self.orphans} messages kept raw, their channel's definition lost" if self.orphans else ""
            bad = f"; {self.unreadable} unreadable messages left out (too large or too deep)" if self.unreadable else ""
            return f"{head}; LOST DATA: {what}{orphan}{bad}"
        return f"{head}; nothing lost ({self.end.describe()})"


def recover(src: str, dst: str) -> RecoverResult:
    if os.path.abspath(src) == os.path.abspath(dst):
        raise ReplayError(f"{dst}: the output must be a new file, not the input")
    with Recording(src) as rec:  # the same one-line checks: missing, empty, not MCAP
        size = rec.size
    if os.path.isdir(dst):
        raise ReplayError(f"{dst}: is a directory; give the new file's name")
    try:
        Path(dst).parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReplayError(f"{dst}: cannot create its folder ({exc.strerror or exc})") from None
    tmp = Path(f"{dst}.part")
    try:
        result = _copy(src, size, tmp)
        _verify(tmp, result.messages)
        os.replace(tmp, dst)
        return result
    except BaseException:
        tmp.unlink(missing_ok=True)  # never leave a half-written copy behind
        raise


def _verify(path: Path, written: int) -> None:
    """Read the copy back as every reader does: all its messages, nothing skipped."""
    try:
        with Recording(str(path)) as rec:
            if not rec.complete:
                raise ReplayError("it has no valid summary")
            read = sum(1 for _ in rec.messages(ordered=False))
            if read != written or rec.skipped_line():
                raise ReplayError(f"{read} of {written} messages read back; {rec.skipped_line() or 'nothing skipped'}")
    except ReplayError as exc:
        raise ReplayError(f"the recovered copy does not read back ({exc}); nothing was written") from None


def _copy(src: str, size: int, tmp: Path) -> RecoverResult:
    schemas: dict[int, int] = {}  # old id -> new id
    channels: dict[int, int] = {}
    json_channels: set[int] = set()
    counts = {"messages": 0, "metadata": 0, "attachments": 0, "orphans": 0, "unreadable": 0}
    with open(src, "rb") as f_in, open(tmp, "wb") as f_out:
        scanner = Scanner(f_in, size, attachments=True)
        writer: Writer | None = None
        library = "qubot-fleet recover"
        for record in scanner.records():
            if isinstance(record, Header):
                library = record.library or library
                continue
            if writer is None:
                writer = Writer(f_out, compression=CompressionType.ZSTD)
                writer.start(profile="", library=library)
            if isinstance(record, Schema):
                if record.id not in schemas:
                    schemas[record.id] = writer.register_schema(record.name, record.encoding, bytes(record.data))
            elif isinstance(record, Channel):
                if record.message_encoding == "json":
                    json_channels.add(record.id)
                if record.id not in channels:
                    sid = schemas.get(record.schema_id, 0) if record.schema_id else 0
                    channels[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, sid, dict(record.metadata)
                    )
            elif isinstance(record, Message):
                if bounds.unreadable(bytes(record.data), record.channel_id in json_channels):
                    counts["unreadable"] += 1
                    continue
                cid = channels.get(record.channel_id)
                if cid is None:  # its channel was defined in a lost chunk: keep the bytes anyway
                    counts["orphans"] += 1
                    cid = channels[record.channel_id] = writer.register_channel(
                        f"/lost-channel-{record.channel_id}",
                        "",
                        0,
                        {"role": "unknown", "note": "channel definition lost; recovered raw"},
                    )
                writer.add_message(
                    cid,
                    log_time=record.log_time,
                    data=bytes(record.data),
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                )
                counts["messages"] += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                counts["metadata"] += 1
            elif isinstance(record, Attachment):
                writer.add_attachment(
                    record.create_time, record.log_time, record.name, record.media_type, bytes(record.data)
                )
                counts["attachments"] += 1
        if writer is None:
            writer = Writer(f_out, compression=CompressionType.ZSTD)
            writer.start(profile="", library=library)
        writer.finish()
        f_out.flush()
        os.fsync(f_out.fileno())
    return RecoverResult(
        counts["messages"],
        len(channels),
        counts["metadata"],
        counts["attachments"],
        counts["orphans"],
        scanner.end,
        counts["unreadable"],
    )
