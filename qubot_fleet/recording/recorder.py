"""The recorder: everything said on the fleet's mesh, written to MCAP as it happens.

Why this shape: the hot path (`record_sample`) finds the sample's channel in a dict,
checks the first and last byte, and hands the bytes to the Foxglove SDK's Rust writer:
no JSON parsing, no validation, no drawing. What needs parsing happens on the
recorder's own timer, 10 times a second, on a bounded amount of data: the latest
state of each qubot is validated and drawn (so scenes come at most 10 Hz per qubot,
whatever the state rate), task records and events (a few per task) are validated and
turned into log lines and the task table, and the latest message of every other key is
validated. A message found invalid there is counted (`invalid`) and logged once per key.

The channels live in a `foxglove.Context`: the MCAP file is one sink of it, and the
live view (`live.py`, the SDK's WebSocket server) can be another, so what Foxglove
shows live is exactly what is recorded. `path=None` records nothing and only serves.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Literal

import foxglove
from pydantic import BaseModel

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import KIND_MODELS, DecodeError, decode, encode, to_bytes
from qubot_fleet.contract.keys import below_fleet, check_id
from qubot_fleet.recording import channels as ch
from qubot_fleet.recording.foxglove import LOG_INFO, LOG_WARNING, SceneBuilder, dumps, log_record
from qubot_fleet.recording.provenance import file_metadata
from qubot_fleet.recording.routes import MAX_ROUTES, Routes
from qubot_fleet.recording.sdkfile import RecordingError, SdkFile, free_path, split_path
from qubot_fleet.recording.views import TaskViews
from qubot_fleet.world.grid import World

log = logging.getLogger("qubot_fleet.recorder")

METADATA_NAME = "qubot-fleet"
DEFAULT_CHUNK_SIZE = 1 << 20
TICK_S = 0.1  # the timer: scenes at most 10 Hz per qubot
TABLE_S = 1.0  # the task table (up to 200 rows) at most once a second
SIDE_QUEUE = 100_000  # task records and events waiting for the timer

__all__ = ["Recorder", "RecordingError", "free_path", "split_path"]


class Recorder:
    """Writes samples, liveliness changes and query exchanges of fleet `fleet` to `path`.

    An existing `path` is never overwritten (unless `overwrite`): the recording goes to
    the next free `<stem>.N.mcap`. With `split_size` (bytes) or `split_duration`
    (seconds) the files are `<stem>_000.mcap`, `<stem>_001.mcap`, ...
    `topics` / `exclude` are regexes on the key: a key is recorded when it matches one
    of `topics` (all when none) and none of `exclude`.
    """

    def __init__(
        self,
        path: str | None,
        fleet: str,
        metadata: dict[str, str],
        world: World | None = None,
        split_size: int | None = None,
        split_duration: float | None = None,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval: float = 0.5,
        overwrite: bool = False,
        topics: list[str] | None = None,
        exclude: list[str] | None = None,
    ) -> None:
        check_id(fleet, "fleet")
        if split_size is not None and split_size < 4096:
            raise ValueError(f"split size must be at least 4096 bytes, got {split_size}")
        if split_duration is not None and split_duration <= 0:
            raise ValueError(f"split duration must be positive, got {split_duration}")
        if not 0 < flush_interval <= 1.0:
            raise ValueError(f"flush interval must be in (0, 1] s, got {flush_interval}")
        self.fleet = fleet
        self._metadata = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._world = world
        self._split_size = split_size
        self._split_ns = int(split_duration * 1e9) if split_duration else None
        self._splitting = split_size is not None or split_duration is not None
        self._chunk_size = chunk_size
        self._overwrite = overwrite
        self._flush_interval = flush_interval
        self.context = foxglove.Context()
        self.routes = Routes(fleet, self.context, topics, exclude)
        self._lock = threading.RLock()  # a file switch against the writers
        self._scene = SceneBuilder(world)
        self._views = TaskViews()
        self._latest: dict[str, tuple[str, bytes, int]] = {}  # key -> (kind, bytes, log ns): for the timer
        self._side: deque[tuple[str, bytes, int]] = deque(maxlen=SIDE_QUEUE)
        self._invalid_keys: set[str] = set()
        self._next_table = 0.0
        self._liveliness_seq = 0
        self._closed = False
        names = ("messages", "bytes", "undecodable", "invalid", "unknown", "filtered", "digested", "derived", "errors")
        self._counts = dict.fromkeys(names, 0)
        self._write_error = ""
        self._lost = False
        self._paths: list[str] = []
        self._started_ns = time.time_ns()
        self._last_log_ns = 0
        self._file: SdkFile | None = None
        self._base: Path | None = None
        if path is not None:
            self._base = free_path(Path(path), overwrite)
            if self._base != Path(path):
                log.info("%s exists: recording to %s (never overwritten)", path, self._base)
            self._file = self._open(0, self._started_ns)
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._tick_loop, name="recorder-timer", daemon=True)
        self._timer.start()

    # ---- files ---------------------------------------------------------------------

    def _open(self, index: int, log_ns: int) -> SdkFile:
        base = self._base
        if base is None:
            raise RecordingError("no recording path")
        path = split_path(base, index) if self._splitting else base
        f = SdkFile(path, self.context, self._chunk_size, self._overwrite)
        self._paths.append(str(path))
        try:
            f.add_metadata(
                METADATA_NAME,
                file_metadata(
                    self.fleet,
                    self._started_ns,
                    index,
                    self._split_size,
                    self._split_ns,
                    self._world,
                    self.routes,
                    self._metadata,
                ),
            )
            if self._world is not None and self._world.text:
                name = self._world.name
                f.add_attachment(f"world/{name}.txt", "text/plain", self._world.text.encode("utf-8"), log_ns)
        except OSError as exc:  # e.g. a full device: nothing can be recorded there
            try:
                f.finish()
            except OSError:
                pass
            raise RecordingError(f"cannot record to {path}: {exc}") from None
        self._scene.reset()
        return f

    def _maybe_roll(self) -> None:
        f = self._file
        if f is None or f.messages == 0:
            return
        too_big = self._split_size is not None and f.size() >= self._split_size
        too_long = (
            self._split_ns is not None
            and f.first_log_ns is not None
            and self._last_log_ns - f.first_log_ns >= self._split_ns
        )
        if too_big or too_long:
            self._log(self._last_log_ns, LOG_INFO, "recording continues in the next file", "recorder")
            with self._lock:  # nothing is written while the sink changes
                f.finish()
                self._file = self._open(len(self._paths), self._last_log_ns)

    # ---- the hot path --------------------------------------------------------------

    def record_sample(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """A sample received on `key` at `log_time_ns`; recorded as received, decoded or not."""
        entry = self.routes.known.get(key)
        if entry is None:
            entry = self.routes.route(key)
        chan, tap = entry
        if chan is None:
            self._counts["filtered"] += 1
            return
        data = payload if type(payload) is bytes else to_bytes(payload)
        if not ch.looks_like_object(data):
            self._undecodable("sample", key, data, log_time_ns, "not a JSON object")
            return
        if tap[0] == "e":  # an envelope family: the key goes inside
            data = ch.envelope(key, data)
            tap = tap[9:]
        with self._lock:  # counters too: samples and exchanges come from several threads
            if self._closed:
                return
            chan.log(data, log_time_ns)
            f = self._file
            if f is not None:
                f.messages += 1
                if f.first_log_ns is None:
                    f.first_log_ns = log_time_ns
            self._counts["messages"] += 1
            self._counts["bytes"] += len(data)
            if log_time_ns > self._last_log_ns:
                self._last_log_ns = log_time_ns
        if tap == "side":
            self._side.append((key, data, log_time_ns))
        else:
            self._latest[key] = (tap, data, log_time_ns)

    def _undecodable(self, role: str, key: str, data: bytes, log_ns: int, why: str) -> None:
        self._counts["undecodable"] += 1
        self._write(ch.undecodable_family(self.fleet), ch.frame(role, key, data), log_ns, primary=True)
        self._log(log_ns, LOG_WARNING, f"undecodable payload on {key}: {why}", "recorder")

    def _write(self, spec: ch.ChannelSpec, data: bytes, log_ns: int, primary: bool = False) -> None:
        chan = self.routes.channel(spec)
        with self._lock:
            if self._closed:
                return
            chan.log(data, log_ns)
            f = self._file
            if primary and f is not None:
                f.messages += 1
                if f.first_log_ns is None:
                    f.first_log_ns = log_ns
            if primary:
                self._counts["messages"] += 1
                self._counts["bytes"] += len(data)
                if log_ns > self._last_log_ns:
                    self._last_log_ns = log_ns
            else:
                self._counts["derived"] += 1

    def _derived(self, spec: ch.ChannelSpec, obj: dict[str, Any], log_ns: int) -> None:
        self._write(spec, dumps(obj), log_ns)

    def _log(self, log_ns: int, level: int, text: str, name: str) -> None:
        self._derived(ch.log_channel(), log_record(log_ns, level, text, name), log_ns)

    def note(self, text: str, log_time_ns: int, warning: bool = False, name: str = "mainframe") -> None:
        """A line in the recording's log (`/foxglove/log`) for what no message shows (a
        live-view call and its origin)."""
        self._log(log_time_ns, LOG_WARNING if warning else LOG_INFO, text, name)

    def record_liveliness(self, key: str, kind: Literal["put", "delete"], log_time_ns: int) -> None:
        """A liveliness token appearing (`put`) or going (`delete`)."""
        if kind not in ("put", "delete"):
            raise ValueError(f"liveliness kind must be 'put' or 'delete', got {kind!r}")
        change = m.LivelinessChange(key=str(key), kind=kind, stamp_ns=max(0, log_time_ns))
        self._write(ch.liveliness_channel(self.fleet), encode(change), log_time_ns, primary=True)
        who = below_fleet(key)
        level = LOG_INFO if kind == "put" else LOG_WARNING
        self._log(log_time_ns, level, f"{who} {'joined' if kind == 'put' else 'left'}", "liveliness")
        if kind == "delete" and ch.key_kind(str(key)) == "qubot_token":
            qubot = str(key).rsplit("/", 1)[-1]
            self._side.append((f"gone:{qubot}", b"", log_time_ns))

    def record_exchange(self, key: str, request: bytes, reply: bytes, ok: bool, log_time_ns: int) -> None:
        """A query answered or sent on `key` (its selector kept): the request on the exchange
        query channel, the reply on the exchange reply channel, each an envelope."""
        plain = ch.strip_parameters(key)
        if not self.routes.wanted(plain):
            self._counts["filtered"] += 2
            return
        kind = ch.key_kind(plain) or ""
        for part, payload, good in (("query", request, True), ("reply", reply, ok)):
            try:
                data = to_bytes(payload)
            except DecodeError as exc:
                self._undecodable(part, key, b"", log_time_ns, str(exc))
                continue
            if part == "query" and not ch.keeps_request(kind, ok, data):
                data = ch.digest_payload(data, ok)
                self._counts["digested"] += 1
            elif part == "reply" and ch.looks_like_object(data) and not ch.keeps_reply(kind, ok, data):
                data = ch.digest_payload(data, ok, "a reply its model does not accept")
                self._counts["digested"] += 1
            if data and not ch.looks_like_object(data):
                self._undecodable(part, key, data, log_time_ns, "not a JSON object")
                continue
            body = ch.exchange_envelope(key, kind, good, data or None)
            self._write(ch.exchange_family(self.fleet, part), body, log_time_ns, primary=True)

    # ---- the timer: validation, scenes, log lines, tables, flush, split ---------------

    def _tick_loop(self) -> None:
        next_flush = time.monotonic() + self._flush_interval
        while not self._stop.wait(TICK_S):
            try:
                self._tick()
                if time.monotonic() >= next_flush:
                    next_flush = time.monotonic() + self._flush_interval
                    self._flush()
            except Exception as exc:  # the timer must outlive any one bad message
                self._error("timer", exc)

    def _flush(self) -> None:
        f = self._file
        if f is None or self._closed:
            return
        try:
            with self._lock:
                f.flush()
            self._maybe_roll()
        except OSError as exc:
            self._lost = True
            self._write_error = f"{type(exc).__name__}: {exc}"
            self._error("flush", exc)

    def _error(self, what: str, exc: Exception) -> None:
        self._counts["errors"] += 1
        if self._counts["errors"] <= 5:
            log.error("recorder %s failed (%s): %s", what, type(exc).__name__, exc)

    def _invalid(self, key: str, why: str, ns: int) -> None:
        self._counts["invalid"] += 1
        if key not in self._invalid_keys and len(self._invalid_keys) < MAX_ROUTES:
            self._invalid_keys.add(key)
            self._log(ns, LOG_WARNING, f"invalid message on {key}: {why}", "recorder")

    def _decode(self, key: str, data: bytes, ns: int, envelope: bool) -> BaseModel | None:
        model = KIND_MODELS.get(ch.key_kind(ch.strip_parameters(key)) or "")
        if envelope:
            data = data[data.index(b',"message":') + 11 : -1]
        if model is None:
            return None
        try:
            return decode(data, model)
        except DecodeError as exc:
            self._invalid(key, str(exc), ns)
            return None

    def _tick(self) -> None:
        """What the hot path left for later; bounded by the fleet's size per tick."""
        latest, self._latest = self._latest, {}
        side = []
        while self._side:
            side.append(self._side.popleft())
        for key, data, ns in side:
            if key.startswith("gone:"):
                self._draw_pending()
                self._derived(ch.scene_channel(), self._scene.on_qubot_gone(key[5:], ns), ns)
                continue
            message = self._decode(key, data, ns, envelope=False)
            for level, text, name in self._views.on_message(message):
                self._log(ns, level, text, name)
            if isinstance(message, m.TaskEvent) and isinstance(message.result, dict):
                cells = message.result.get("anomaly_cells")
                found = self._scene.on_anomalies(message.qubot, cells, ns) if isinstance(cells, list) else None
                if found is not None:
                    self._derived(ch.scene_channel(), found, ns)
        if self._views.dirty and time.monotonic() >= self._next_table:
            self._next_table = time.monotonic() + TABLE_S
            self._derived(ch.tasks_table_channel(), self._views.table(self._last_log_ns), self._last_log_ns)
        for key, (tap, data, ns) in list(latest.items()):
            message = self._decode(key, data, ns, envelope=tap.startswith("envelope"))
            if isinstance(message, m.QubotState):
                for update in self._scene.on_state(message, ns):
                    self._derived(ch.scene_channel(), update, ns)
        if latest or side:
            walls = self._scene.walls_due(self._last_log_ns)
            if walls is not None:
                self._derived(ch.scene_channel(), walls, self._last_log_ns)
        self._draw_pending()

    def _draw_pending(self) -> None:
        for update, ns in self._scene.take_pending():
            self._derived(ch.scene_channel(), update, ns)

    # ---- reporting and finishing ---------------------------------------------------

    def stats(self) -> dict[str, Any]:
        """Counters for `status` and the mainframe's heartbeat (all JSON-friendly)."""
        out: dict[str, Any] = dict(self._counts)
        out["channels"] = len(self.routes.channels)
        out["files"] = len(self._paths)
        out["path"] = self._paths[-1] if self._paths else ""
        out["paths"] = list(self._paths)
        out["closed"] = self._closed
        out["write_error"] = self._write_error
        out["lost"] = self._lost
        return out

    @property
    def lost_data(self) -> bool:
        """True when a write failed: part of what was recorded is not in the file."""
        return self._lost

    @property
    def paths(self) -> list[str]:
        return list(self._paths)

    def close(self) -> None:
        """Finish the file (summary, indexes, footer); safe to call twice and from any thread."""
        if self._closed:
            return
        self._stop.set()
        if self._timer is not threading.current_thread():
            self._timer.join(timeout=5)
        try:
            self._next_table = 0.0  # the last table goes in, whatever the rate limit
            self._tick()
            if self._file is not None and self._file.messages:
                self._log(self._last_log_ns, LOG_INFO, "recording finished", "recorder")
        except Exception as exc:
            self._error("close", exc)
        with self._lock:
            self._closed = True
            if self._file is not None:
                try:
                    self._file.finish()
                except OSError as exc:
                    self._lost = True
                    self._write_error = f"{type(exc).__name__}: {exc}"
                    self._error("finish", exc)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
