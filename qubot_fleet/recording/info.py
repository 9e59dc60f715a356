"""`replay info`: what a recording holds, from its summary when it has one, else by one scan."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.recording.reader import ChannelInfo, Expander, Recording
from qubot_fleet.recording.tasks import TaskBook


def iso(ns: int | None) -> str:
    if ns is None:
        return "-"
    t = dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC)
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def human_bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{n} B"


@dataclass
class ChannelStats:
    channel: ChannelInfo
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class Info:
    path: str
    size: int
    state: str
    library: str
    start_ns: int | None = None
    end_ns: int | None = None
    messages: int = 0
    chunks: int | None = None
    channels: list[ChannelStats] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    attachments: list[tuple[str, str, int]] = field(default_factory=list)
    tasks: dict[str, int] = field(default_factory=dict)
    skipped: str | None = None  # what reading left out (Recording.skipped_line)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    def to_json(self) -> dict[str, Any]:
        dur = self.duration_s
        return {
            "path": self.path,
            "size": self.size,
            "state": self.state,
            "library": self.library,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": dur,
            "messages": self.messages,
            "chunks": self.chunks,
            "channels": [
                {
                    "topic": c.channel.topic,
                    "count": c.count,
                    "rate_hz": _rate(c.count, dur),
                    "schema": c.channel.schema_name or None,
                    "schema_encoding": c.channel.schema_encoding or None,
                    "message_encoding": c.channel.message_encoding,
                    "role": c.channel.role,
                }
                for c in self.channels
            ],
            "metadata": {name: data for name, data in self.metadata},
            "attachments": [{"name": n, "media_type": t, "size": s} for n, t, s in self.attachments],
            "tasks": self.tasks,
            "skipped": self.skipped,
        }


def _rate(count: int, duration_s: float) -> float:
    return round(count / duration_s, 3) if duration_s > 0 else 0.0


def gather(rec: Recording) -> Info:
    """Everything `info` shows. Counts come from the summary's statistics when present;
    the task summary always needs one pass over the task-related channels."""
    info = Info(rec.path, rec.size, "complete" if rec.complete else "unfinished", rec.header_library())
    stats = rec.summary.statistics if rec.summary is not None else None
    book = TaskBook()
    if stats is not None and rec.channels() is not None:
        chans = {c.id: ChannelStats(c) for c in rec.channels() or []}
        for cid, n in stats.channel_message_counts.items():
            if cid in chans:
                chans[cid].count = n
        info.messages = stats.message_count
        info.chunks = stats.chunk_count
        if stats.message_count:
            info.start_ns, info.end_ns = stats.message_start_time, stats.message_end_time
        info.channels = sorted(chans.values(), key=lambda c: c.channel.topic)
        for item in rec.messages(topics=TaskBook.wants):
            book.feed(item)
    else:
        # Counted per channel as written (a family is one channel, whatever keys it holds,
        # as the summary counts it); the task book reads the expanded items.
        seen: dict[tuple[int, str], ChannelStats] = {}
        expander = Expander()
        for item in rec.messages(ordered=False, expand=False):
            key = (item.channel.id, item.channel.topic)
            cs = seen.get(key)
            if cs is None:
                cs = seen[key] = ChannelStats(item.channel)
            cs.count += 1
            cs.first_ns = item.log_time if cs.first_ns is None else min(cs.first_ns, item.log_time)
            cs.last_ns = item.log_time if cs.last_ns is None else max(cs.last_ns, item.log_time)
            info.messages += 1
            info.start_ns = item.log_time if info.start_ns is None else min(info.start_ns, item.log_time)
            info.end_ns = item.log_time if info.end_ns is None else max(info.end_ns, item.log_time)
            expanded = expander.expand(item) if item.channel.metadata.get("layout") else item
            if TaskBook.wants(expanded.channel):
                book.feed(expanded)
        info.channels = sorted(seen.values(), key=lambda c: c.channel.topic)
        end = rec.scan_end
        if end is not None:
            info.state = end.describe()
    info.metadata = list(rec.metadata())
    info.attachments = [(name, media, len(data)) for name, media, _t, data in rec.attachments()]
    info.tasks = book.state_counts()
    info.skipped = rec.skipped_line()
    return info


def runs_line(path: str) -> list[str]:
    """Which recording on this path is current: a restart never overwrites, it numbers."""
    from pathlib import Path

    from qubot_fleet.recording.sdkfile import runs_of

    runs = runs_of(Path(path))
    if len(runs) < 2:
        return []
    current = runs[-1]
    which = "this file" if current.resolve() == Path(path).resolve() else str(current)
    return [f"runs:        {len(runs)} recordings on this path; the current (newest) is {which}"]


def head_lines(info: Info) -> list[str]:
    """What comes before the channel table."""
    return [
        f"file:        {info.path} ({human_bytes(info.size)}, {info.state})",
        *runs_line(info.path),
        f"library:     {info.library or '-'}",
        f"start:       {iso(info.start_ns)}",
        f"end:         {iso(info.end_ns)}",
        f"duration:    {info.duration_s:.3f} s",
        f"messages:    {info.messages} on {len(info.channels)} channels"
        + (f", {info.chunks} chunks" if info.chunks is not None else ""),
        "channels:",
    ]


CHANNEL_HEADERS = ("topic", "count", "rate Hz", "schema")


def channel_rows(info: Info) -> list[list[str]]:
    """A row per channel under CHANNEL_HEADERS (the command lays them out)."""
    dur = info.duration_s
    return [
        [
            c.channel.topic,
            str(c.count),
            f"{_rate(c.count, dur):.2f}",
            c.channel.schema_name or f"(none, {c.channel.message_encoding or 'raw'})",
        ]
        for c in info.channels
    ]


def tail_lines(info: Info) -> list[str]:
    """What comes after the channel table: metadata, attachments, tasks."""
    lines = [info.skipped] if info.skipped else []
    for name, data in info.metadata:
        lines.append(f"metadata {name}:")
        for k in sorted(data):
            lines.append(f"  {k}: {data[k]}")
    if info.attachments:
        lines.append("attachments:")
        for name, media, size in info.attachments:
            lines.append(f"  {name}  {media}  {human_bytes(size)}")
    if info.tasks:
        total = sum(info.tasks.values())
        parts = ", ".join(f"{k} {v}" for k, v in sorted(info.tasks.items()))
        lines.append(f"tasks:       {total} ({parts}); `qubot-fleet replay tasks {info.path}` for each one")
    else:
        lines.append("tasks:       none recorded")
    return lines
