"""The live mesh from a terminal, as `ros2 topic` shows a graph: keys, kinds, rates,
liveliness tokens and samples decoded per the contract (or as ROS 2 messages).

Why here: only the mesh layer opens subscribers; what a key is and how its payload reads
is the contract's (`contract.keys.parse_key`, `codec.KIND_MODELS`) or rmw_zenoh's
(`ros2.graph`), never guessed from the bytes. The zenoh callback only queues the sample;
decoding and rates happen on the caller's thread, with its clock passed in (`Rates`).
"""

from __future__ import annotations

import base64
import json
import math
import queue
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.contract.codec import KIND_MODELS, DecodeError, decode
from qubot_fleet.contract.keys import BadKey, parse_key
from qubot_fleet.mesh.attachment import AttachmentError
from qubot_fleet.mesh.attachment import decode as decode_attachment
from qubot_fleet.ros2.graph import TokenError, parse_data_key, parse_token

__all__ = ["Rates", "Seen", "Tap", "decoded", "kind_of", "liveliness_tokens", "token_row", "watch"]

MAX_KEYS = 10_000  # rates are kept for at most this many keys, whatever a peer invents


@dataclass(frozen=True)
class Seen:
    key: str
    payload: bytes
    attachment: bytes | None
    encoding: str
    delete: bool
    t: float  # when it arrived (the caller's clock, read on the zenoh thread: a float only)


class Tap:
    """A subscriber whose callback only queues; `get` hands samples to the caller's thread."""

    def __init__(self, session: Any, keyexpr: str, clock: Any, maxsize: int = 100_000) -> None:
        self.dropped = 0
        self._queue: queue.Queue[Seen] = queue.Queue(maxsize=maxsize)
        self._clock = clock
        self._sub = session.declare_subscriber(keyexpr, self._on)

    def _on(self, sample: Any) -> None:
        att = sample.attachment
        seen = Seen(
            str(sample.key_expr),
            sample.payload.to_bytes(),
            att.to_bytes() if att is not None else None,
            str(sample.encoding),
            str(sample.kind).upper().endswith("DELETE"),
            self._clock(),
        )
        try:
            self._queue.put_nowait(seen)
        except queue.Full:
            self.dropped += 1

    def get(self, timeout: float) -> Seen | None:
        try:
            return self._queue.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None

    def close(self) -> None:
        self._sub.undeclare()


def kind_of(key: str) -> str:
    """What a key carries: a contract message's name, `ros2 <type>`, or `other`."""
    try:
        model = KIND_MODELS.get(parse_key(key).kind)
    except BadKey:
        model = None
    if model is not None:
        return model.__name__
    topic = parse_data_key(key)
    return f"ros2 {topic.type_name}" if topic is not None else "other"


def decoded(seen: Seen) -> dict[str, Any]:
    """One sample as JSON values: key, kind, the message (or why it does not decode)."""
    out: dict[str, Any] = {"key": seen.key, "kind": kind_of(seen.key)}
    if seen.delete:
        out["delete"] = True
        return out
    try:
        model = KIND_MODELS.get(parse_key(seen.key).kind)
    except BadKey:
        model = None
    if model is not None:
        try:
            out["message"] = decode(seen.payload, model).model_dump(mode="json")
        except DecodeError as exc:
            out["error"] = str(exc)
        return out
    topic = parse_data_key(seen.key)
    if topic is not None:
        from qubot_fleet.ros2 import messages as rm

        out["topic"] = topic.name
        try:
            out["message"] = rm.to_dict(rm.decode(topic.type_name, seen.payload))
        except Exception as exc:  # rosbags raises its own errors for short or foreign bytes
            out["error"] = f"not a {topic.type_name} in CDR: {exc}"
        if seen.attachment is not None:
            try:
                a = decode_attachment(seen.attachment)
                out["attachment"] = {
                    "sequence_number": a.sequence_number,
                    "source_timestamp_ns": a.source_timestamp_ns,
                    "source_gid": a.source_gid.hex(),
                }
            except AttachmentError as exc:
                out["attachment_error"] = str(exc)
        return out
    try:
        out["message"] = json.loads(seen.payload)
    except (ValueError, UnicodeDecodeError):
        out["base64"] = base64.b64encode(seen.payload[:4096]).decode()
        out["size"] = len(seen.payload)
    return out


@dataclass
class _KeyStats:
    kind: str
    count: int = 0
    bytes: int = 0
    first: float = 0.0
    last: float = 0.0
    gaps: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))


class Rates:
    """Counts, rates and arrival periods per key, from arrival times the caller passes in."""

    def __init__(self) -> None:
        self._keys: dict[str, _KeyStats] = {}
        self.overflow = 0

    def add(self, key: str, t: float, size: int) -> None:
        st = self._keys.get(key)
        if st is None:
            if len(self._keys) >= MAX_KEYS:
                self.overflow += 1
                return
            st = self._keys[key] = _KeyStats(kind_of(key), first=t, last=t)
        elif t >= st.last:
            st.gaps.append(t - st.last)
            st.last = t
        st.count += 1
        st.bytes += size

    def rows(self, window_s: float) -> list[dict[str, Any]]:
        """One row per key: kind, count, rate over `window_s` (seconds watched), bytes per second."""
        out = []
        for key, st in sorted(self._keys.items()):
            out.append(
                {
                    "key": key,
                    "kind": st.kind,
                    "count": st.count,
                    "hz": st.count / window_s if window_s > 0 else 0.0,
                    "bytes_per_s": st.bytes / window_s if window_s > 0 else 0.0,
                }
            )
        return out

    def periods(self) -> dict[str, dict[str, float]]:
        """`ros2 topic hz`'s view per key: the mean rate from arrival periods, and their spread."""
        out = {}
        for key, st in sorted(self._keys.items()):
            gaps = list(st.gaps)
            if not gaps:
                continue
            mean = sum(gaps) / len(gaps)
            std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
            out[key] = {
                "hz": 1.0 / mean if mean > 0 else math.inf,
                "min_s": min(gaps),
                "max_s": max(gaps),
                "std_s": std,
                "window": float(len(gaps) + 1),
            }
        return out


def liveliness_tokens(session: Any, timeout: float) -> list[str]:
    """Every liveliness token on the mesh now: the fleet's (`qf/**`) and ROS 2's (`@ros2_lv/**`)."""
    found: set[str] = set()
    for selector in ("**", "@ros2_lv/**"):
        for reply in session.liveliness().get(selector, timeout=timeout):
            if reply.ok is not None:
                found.add(str(reply.ok.key_expr))
    return sorted(found)


def token_row(token: str) -> dict[str, str]:
    """What a token names: a fleet process (`parse_key`) or a ROS 2 entity (`parse_token`)."""
    if token.startswith("@ros2_lv/"):
        try:
            e = parse_token(token)
        except TokenError as exc:
            return {"token": token, "what": "ros2 ?", "detail": str(exc)}
        kinds = {"NN": "node", "MP": "publisher", "MS": "subscription", "SS": "service", "SC": "client"}
        detail = e.node_name if e.topic is None else f"{e.node_name} {e.topic.name} [{e.topic.type_name}]"
        return {"token": token, "what": f"ros2 {kinds[e.kind]}", "detail": detail}
    try:
        parsed = parse_key(token)
    except BadKey:
        return {"token": token, "what": "other", "detail": ""}
    return {"token": token, "what": parsed.kind, "detail": parsed.qubot or ""}


def watch(
    session: Any,
    keyexpr: str,
    clock: Any,
    stop: Any,
    on_sample: Any,
    duration: float | None = None,
    count: int | None = None,
    on_tick: Any = None,
    tick_s: float = 1.0,
) -> int:
    """Hand every sample of `keyexpr` to `on_sample` (on this thread) until `duration`
    seconds, `count` samples, or `stop` (Ctrl-C); `on_tick(now)` every `tick_s`. Returns
    how many samples were handed over."""
    tap = Tap(session, keyexpr, clock)
    start = clock()
    next_tick = start + tick_s
    seen = 0
    try:
        while not stop.is_set() and (count is None or seen < count):
            now = clock()
            if duration is not None and now - start >= duration:
                break
            wait = min(0.1, next_tick - now)
            if duration is not None:
                wait = min(wait, start + duration - now)
            sample = tap.get(wait)
            if sample is not None:
                on_sample(sample)
                seen += 1
            if on_tick is not None and clock() >= next_tick:
                on_tick(clock())
                next_tick += tick_s
    finally:
        tap.close()
    return seen
