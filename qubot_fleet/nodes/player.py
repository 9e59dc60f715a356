"""`replay play`: a recording published back onto the mesh with its original timing.

What is played: every sample (also the undecodable ones, byte for byte, on the key
they came on; JSON ones with `stamp_ns` moved to the time of playing) and the liveliness
tokens (declared and withdrawn as recorded), so any zenoh client, `status --watch` or
another recorder sees a live fleet. What is not: the mainframe's recorded queries and
replies (a query is a conversation, not a sample; `replay_board.TaskBoard` answers the
task queries from the replayed task records instead) and the Foxglove channels
(derived; a recorder derives them again). Channels of
foreign files are played on their topic when it is a valid key expression.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from qubot_fleet.contract.keys import with_fleet
from qubot_fleet.nodes.lifecycle import StopFlag
from qubot_fleet.nodes.replay_board import restamp
from qubot_fleet.recording.reader import ChannelInfo, Item, Recording, TopicFilter

PLAYED_ROLES = ("sample", "unknown")


@dataclass
class PlayOptions:
    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0
    topics: TopicFilter | None = None
    fleet: str | None = None
    warmup: float = 0.5
    restamp: bool = True  # stamp_ns moved to the time of playing: the replayed fleet looks live


@dataclass
class PlayResult:
    messages: int = 0
    liveliness: int = 0
    skipped: int = 0
    loops: int = 0
    seconds: float = 0.0


class Player:
    def __init__(
        self,
        session: Any,
        rec: Recording,
        opts: PlayOptions,
        stop: StopFlag,
        progress: Callable[[str], None] | None = None,
        board: Any = None,
    ) -> None:
        import zenoh

        self._zenoh = zenoh
        self._session = session
        self._rec = rec
        self._opts = opts
        self._stop = stop
        self._progress = progress
        self._board = board  # replay_board.TaskBoard, or None (--no-mainframe)
        self._targets: dict[int, str | None] = {}
        self._tokens: dict[str, Any] = {}
        self._json = zenoh.Encoding.APPLICATION_JSON
        self._raw = zenoh.Encoding.APPLICATION_OCTET_STREAM

    def _target(self, ch: ChannelInfo) -> str | None:
        """The key a channel's messages are put on, or None when it is not played."""
        if ch.id in self._targets:
            return self._targets[ch.id]
        key: str | None = None
        role = ch.role
        if role in PLAYED_ROLES:
            key = ch.key
        elif role == "undecodable" and ch.metadata.get("of") in PLAYED_ROLES:
            key = ch.metadata.get("key")
        elif role == "foreign":
            key = ch.topic.strip("/")
        if key is not None:
            key = with_fleet(key, self._opts.fleet)
            try:
                self._zenoh.KeyExpr(key)
                if "*" in key or "$" in key:
                    raise ValueError("a wildcard is not a key to put on")
            except Exception:  # not a concrete key (e.g. a ROS-style topic with odd characters)
                key = None
        self._targets[ch.id] = key
        return key

    def _liveliness(self, item: Item) -> bool:
        change = item.decoded()
        if (
            not isinstance(change, dict)
            or change.get("kind") not in ("put", "delete")
            or not isinstance(change.get("key"), str)
        ):
            return False
        key = with_fleet(change["key"], self._opts.fleet)
        if change["kind"] == "put" and key not in self._tokens:
            self._tokens[key] = self._session.liveliness().declare_token(key)
        elif change["kind"] == "delete" and key in self._tokens:
            self._tokens.pop(key).undeclare()
        return True

    def _withdraw_tokens(self) -> None:
        for token in self._tokens.values():
            try:
                token.undeclare()
            except Exception:
                pass
        self._tokens.clear()

    def run(self) -> PlayResult:
        opts, result = self._opts, PlayResult()
        first = self._rec.first_log_time()
        if first is None:
            return result
        anchor_ns = first + int(opts.start_offset * 1e9)
        stats = self._rec.summary.statistics if self._rec.summary is not None else None
        total = (stats.message_end_time - anchor_ns) / 1e9 if stats is not None and stats.message_count else None
        began = time.monotonic()
        try:
            while not self._stop.is_set():
                self._pass(anchor_ns, total, result)
                result.loops += 1
                if not opts.loop or self._stop.is_set():
                    break
                self._withdraw_tokens()  # the recording's story starts again
        finally:
            self._withdraw_tokens()
            result.seconds = time.monotonic() - began
        return result

    def _pass(self, anchor_ns: int, total: float | None, result: PlayResult) -> None:
        opts = self._opts
        wall0 = time.monotonic()
        last_report = 0.0
        for item in self._rec.messages(topics=opts.topics, start_ns=anchor_ns):
            due = wall0 + (item.log_time - anchor_ns) / 1e9 / opts.rate
            delay = due - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            if self._stop.is_set():
                return
            ch = item.channel
            if ch.role == "liveliness":
                if self._liveliness(item):
                    result.liveliness += 1
                continue
            key = self._target(ch)
            if key is None:
                result.skipped += 1
                continue
            data = item.data
            if ch.json and opts.restamp:
                data = restamp(data, time.time_ns() - item.log_time)
            if self._board is not None:
                self._board.saw(key, data)
            self._session.put(key, data, encoding=self._json if ch.json else self._raw)
            result.messages += 1
            now = time.monotonic()
            if self._progress is not None and now - last_report >= 0.5:
                last_report = now
                pos = (item.log_time - anchor_ns) / 1e9
                of = f"/{total:.1f}" if total is not None else ""
                self._progress(
                    f"{pos:.1f}{of} s  x{opts.rate:g}  loop {result.loops + 1}  "
                    f"{result.messages} messages, {len(self._tokens)} tokens"
                )


def describe_result(result: PlayResult) -> str:
    return json.dumps(
        {
            "messages": result.messages,
            "liveliness": result.liveliness,
            "skipped": result.skipped,
            "loops": result.loops,
            "seconds": round(result.seconds, 3),
        }
    )


def fleet_of(rec: Recording) -> str:
    """The fleet a recording is of (its metadata), `default` when it does not say."""
    for _name, meta in rec.metadata():
        if meta.get("fleet"):
            return meta["fleet"]
    return "default"
