"""A recording served over the Foxglove WebSocket protocol, with play, pause, seek and speed.

Why a server and not just "open the file": a recording served like a live fleet lets the
same layout, panels and tools work on both, and a remote Foxglove can look at a file
that stays on the machine that recorded it. The channels are the file's own (the same
layout as live), advertised at once; messages are sent at their log times, paced by
the wall clock times the speed Foxglove asks for; the time is broadcast as it goes.
The file is read through `reader.Recording` (within its bounds: a damaged or oversized
chunk is skipped and counted); if the player thread dies anyway, `failed` says why and
the command ends non-zero instead of serving a frozen scene.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from typing import Any

import foxglove
from foxglove.websocket import (
    Capability,
    PlaybackCommand,
    PlaybackControlRequest,
    PlaybackState,
    PlaybackStatus,
    ServerListener,
)

from qubot_fleet.recording.reader import Recording, ReplayError

log = logging.getLogger("qubot_fleet.replay")

MIN_SPEED, MAX_SPEED = 0.01, 100.0


class PortTaken(OSError):
    """The address to serve on cannot be bound (another server has it, or it is not ours)."""

    def __init__(self, host: str, port: int, detail: str) -> None:
        taken = "in use" in detail.lower()
        why = "is taken" if taken else f"cannot be bound ({detail.split(': ', 1)[-1]})"
        super().__init__(f"port {port} on {host} {why}: pass --foxglove {host}:0 for a free one")
        self.host, self.port = host, port


class ReplayServer(ServerListener):
    """Serves `path` on host:port until `close()`; Foxglove drives it (PlaybackControl)."""

    def __init__(self, path: str, host: str, port: int) -> None:
        with Recording(path) as rec:  # one clear line for a missing, empty or foreign file
            summary = rec.summary
            if summary is None or summary.statistics is None or not summary.statistics.message_count:
                raise ReplayError(f"{path}: no summary or no messages (run `replay recover` on an unfinished file)")
            self.start_ns = summary.statistics.message_start_time
            self.end_ns = summary.statistics.message_end_time
            self._channel_defs = [
                (c.topic, c.message_encoding, summary.schemas.get(c.schema_id), dict(c.metadata))
                for c in summary.channels.values()
            ]
        self.path = path
        self.context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        for topic, encoding, schema, metadata in self._channel_defs:
            sdk_schema = None
            if schema is not None:
                sdk_schema = foxglove.Schema(name=schema.name, encoding=schema.encoding, data=schema.data)
            self._channels[topic] = self.context._create_channel(
                topic, message_encoding=encoding, schema=sdk_schema, metadata=metadata
            )
        self._lock = threading.Lock()
        self._status = PlaybackStatus.Paused
        self._speed = 1.0
        self._now = self.start_ns
        self._rec = Recording(path)
        self._iter = self._messages_from(self.start_ns)
        self._anchor: tuple[float, int] | None = None  # (wall clock, log time) at the last play/seek
        self._pending: tuple[str, int, bytes] | None = None
        self._stop = threading.Event()
        self.failed: str | None = None  # why the player thread ended, if it did on its own
        self.sent = 0
        try:
            self.server = foxglove.start_server(
                name=f"qubot-fleet replay {path}",
                host=host,
                port=port,
                context=self.context,
                capabilities=[Capability.PlaybackControl, Capability.Time],
                playback_time_range=(self.start_ns, self.end_ns),
                server_listener=self,
                supported_encodings=["json"],
            )
        except RuntimeError as exc:  # the SDK's error for a port it cannot bind
            self._rec.close()
            raise PortTaken(host, port, str(exc)) from None
        self.host, self.port = host, self.server.port
        self._thread = threading.Thread(target=self._run, name="replay-serve", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _messages_from(self, start_ns: int) -> Iterator[tuple[str, int, bytes]]:
        for item in self._rec.messages(start_ns=start_ns, expand=False):
            yield item.channel.topic, item.log_time, item.data

    # ---- Foxglove's requests (the server's thread) -------------------------------------

    def on_playback_control_request(self, request: PlaybackControlRequest) -> PlaybackState:
        with self._lock:
            did_seek = request.seek_time is not None
            if request.seek_time is not None:
                self._now = min(max(int(request.seek_time), self.start_ns), self.end_ns)
                self._iter = self._messages_from(self._now)
                self._pending = None
            self._speed = min(max(float(request.playback_speed or 1.0), MIN_SPEED), MAX_SPEED)
            self._anchor = None  # pacing restarts from here at the new speed
            if request.playback_command == PlaybackCommand.Play:
                if self._status == PlaybackStatus.Ended and not did_seek:
                    self._now = self.start_ns
                    self._iter = self._messages_from(self.start_ns)
                    self._pending = None
                self._status = PlaybackStatus.Playing
            else:
                self._status = PlaybackStatus.Paused
            return PlaybackState(
                status=self._status,
                current_time=self._now,
                playback_speed=self._speed,
                did_seek=did_seek,
                request_id=request.request_id,
            )

    # ---- the player --------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                wait = self._step()
                if wait > 0:
                    self._stop.wait(wait)
        except Exception as exc:  # the player is the server's reason to be: its end is the command's
            self.failed = f"{type(exc).__name__}: {exc}"
            log.error("%s: the player stopped: %s", self.path, self.failed)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _step(self) -> float:
        """Send the next message if it is due; the seconds to wait before trying again."""
        with self._lock:
            if self._status != PlaybackStatus.Playing:
                return 0.01
            item = self._pending if self._pending is not None else next(self._iter, None)
            self._pending = None
            if item is None:
                self._status = PlaybackStatus.Ended
                self._now = self.end_ns
                self.server.broadcast_playback_state(
                    PlaybackState(PlaybackStatus.Ended, self.end_ns, self._speed, False, None)
                )
                return 0.01
            topic, log_ns, data = item
            if self._anchor is None:
                self._anchor = (time.monotonic(), log_ns)
            wall, anchor_ns = self._anchor
            early = wall + (log_ns - anchor_ns) / 1e9 / self._speed - time.monotonic()
            if early > 0:
                self._pending = item  # not yet: kept, so a pause or a new speed does not lose it
                return min(early, 0.05)
            self._channels[topic].log(data, log_ns)
            self._now = log_ns
            self.sent += 1
            self.server.broadcast_time(log_ns)
            return 0.0

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        try:
            self.server.stop()
        finally:
            self._rec.close()
