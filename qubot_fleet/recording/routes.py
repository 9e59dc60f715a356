"""Where each key's samples go in a recording: its channel, and what the timer does with it.

Why apart from the recorder (`recorder.py`): the route of a key is decided once (the
channel layout of `channels.py`, `--topics`/`--exclude`) and then only looked up on
the hot path; the table is bounded whatever keys a peer invents.
"""

from __future__ import annotations

import re
from typing import Any

import foxglove

from qubot_fleet.recording import channels as ch

MAX_ROUTES = 10_000  # keys remembered; bounded whatever keys a peer invents


def _compile(patterns: list[str] | None, what: str) -> list[re.Pattern[str]]:
    out = []
    for p in patterns or []:
        try:
            out.append(re.compile(p))
        except re.error as exc:
            raise ValueError(f"invalid {what} pattern {p!r}: {exc}") from None
    return out


class Routes:
    """key -> (the SDK channel, or None when filtered out; the timer's tap)."""

    def __init__(self, fleet: str, context: Any, topics: list[str] | None, exclude: list[str] | None) -> None:
        self.fleet = fleet
        self.context = context
        self.topics = _compile(topics, "--topics")
        self.exclude = _compile(exclude, "--exclude")
        self.channels: dict[str, Any] = {}  # topic -> the SDK channel
        self.known: dict[str, tuple[Any, str]] = {}  # key -> (channel or None, tap)

    def channel(self, spec: ch.ChannelSpec) -> Any:
        chan = self.channels.get(spec.topic)
        if chan is None:
            schema = None
            if spec.schema is not None:
                schema = foxglove.Schema(name=spec.schema.name, encoding=spec.schema.encoding, data=spec.schema.data)
            chan = self.context._create_channel(
                spec.topic, message_encoding=spec.message_encoding, schema=schema, metadata=dict(spec.metadata)
            )
            self.channels[spec.topic] = chan
        return chan

    def wanted(self, key: str) -> bool:
        if self.topics and not any(p.search(key) for p in self.topics):
            return False
        return not any(p.search(key) for p in self.exclude)

    def route(self, key: str) -> tuple[Any, str]:
        """Where samples on `key` go and what the timer does with them (decided once per key)."""
        if len(self.known) > MAX_ROUTES:
            self.known.clear()
        plain = ch.strip_parameters(key)
        if not self.wanted(plain):
            entry: tuple[Any, str] = (None, "")
        else:
            spec = ch.route(self.fleet, plain)
            kind = spec.metadata.get("kind", "")
            layout = spec.metadata.get("layout", "")
            tap = "side" if kind in ("task", "qubot_event") else "latest"
            entry = (self.channel(spec), ("envelope-" if layout == ch.ENVELOPE else "") + tap)
        self.known[key] = entry
        return entry
