"""A qubot (or the mainframe's fleet) seen by ROS 2: rmw_zenoh's publishers on the mesh.

Why in the same session: a ROS 2 process using `rmw_zenoh_cpp` on the fleet's router
finds these publishers through their liveliness tokens and reads their samples like any
ROS 2 publisher's, so `ros2 topic echo /qf/q01/pose` needs no bridge process. Each
entity is declared as rmw_zenoh declares its own (`ros2.graph`): a node token, and per
topic a publisher token, a zenoh publisher on the topic's key and an attachment on every
sample (sequence number, source time, GID). Latched topics (the map) are zenoh-ext
advanced publishers with a one-sample cache, which is how rmw_zenoh keeps
TRANSIENT_LOCAL for late subscribers. The messages themselves are built in `ros2.messages`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh
from zenoh.ext import CacheConfig, MissDetectionConfig, declare_advanced_publisher

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.attachment import encode as encode_attachment
from qubot_fleet.ros2 import messages as rm
from qubot_fleet.ros2.graph import Entity, Ros2Options, Topic, data_key, gid, namespace

log = logging.getLogger("qubot_fleet.ros2")

__all__ = ["FleetRos2", "QubotRos2", "RosNode", "open_ros2"]


class _Publisher:
    def __init__(self, session: Any, entity: Entity) -> None:
        topic = entity.topic
        if topic is None:
            raise ValueError(f"a publisher needs a topic: {entity}")
        self.key = data_key(entity.domain, topic.name, topic.type_name, topic.type_hash)
        self.token_key = entity.token()
        self.gid = gid(self.token_key)
        self.seq = 0
        if topic.latched:
            self._pub = declare_advanced_publisher(
                session,
                self.key,
                encoding=zenoh.Encoding.APPLICATION_CDR,
                cache=CacheConfig(max_samples=1),
                sample_miss_detection=MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=None
                ),  # sequence numbers, so no timestamping needed
                publisher_detection=True,
            )
        else:
            self._pub = session.declare_publisher(self.key, encoding=zenoh.Encoding.APPLICATION_CDR)
        self._token = session.liveliness().declare_token(self.token_key)

    def put(self, payload: bytes) -> None:
        self.seq += 1
        self._pub.put(payload, attachment=encode_attachment(self.seq, time.time_ns(), self.gid))

    def close(self) -> None:
        self._token.undeclare()
        self._pub.undeclare()


class RosNode:
    """One ROS 2 node (its token) and its publishers, numbered as rmw_zenoh numbers them."""

    def __init__(self, session: Any, domain: int, ns: str, name: str) -> None:
        self._session = session
        self._node = Entity(domain, str(session.zid()), 0, 0, "NN", ns, name)
        self._token = session.liveliness().declare_token(self._node.token())
        self._publishers: list[_Publisher] = []

    def publisher(self, topic: Topic) -> _Publisher:
        n = self._node
        entity = Entity(n.domain, n.zid, n.nid, len(self._publishers) + 1, "MP", n.namespace, n.node, topic)
        pub = _Publisher(self._session, entity)
        self._publishers.append(pub)
        return pub

    def close(self) -> None:
        for pub in self._publishers:
            pub.close()
        self._token.undeclare()


@dataclass(frozen=True, slots=True)
class _Tick:
    """A tick's state as `ros2.messages` reads it (`StateLike`), built without validation."""

    id: str
    seq: int
    stamp_ns: int
    cell: Sequence[int]
    status: str
    task_id: str | None
    goal: Sequence[int] | None
    world: str | None
    rejected: Mapping[str, int]
    decisions: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class _Reading:
    stamp_ns: int
    field_t: float
    noise_t: float


def open_ros2(
    session: Any, fleet: str, qubot: str, options: Ros2Options | None, world: str | None = None
) -> QubotRos2 | None:
    """The qubot's ROS 2 publishers, or None when `--ros2` is off (or they could not be declared:
    the ROS 2 view never costs the robot)."""
    if options is None:
        return None
    try:
        return QubotRos2(session, fleet, qubot, options, world)
    except Exception as exc:
        log.error("ROS 2 view of %s not started: %s", qubot, exc)
        return None


class QubotRos2:
    """A qubot's pose every tick, its readings as they come, its diagnostics once a second."""

    def __init__(self, session: Any, fleet: str, qubot: str, options: Ros2Options, world: str | None = None) -> None:
        self.fleet, self.qubot, self.world = fleet, qubot, world
        topics = rm.qubot_topics(fleet, qubot, options.distro)
        self._node = RosNode(session, options.domain, namespace(fleet), qubot)
        self._pose = self._node.publisher(topics.pose)
        self._sensors = {name: self._node.publisher(t) for name, t in topics.sensors.items()}
        self._diagnostics = self._node.publisher(topics.diagnostics)
        self._last_diag_ns: int | None = None

    def on_tick(self, seq: int, snap: Any, status: str, rejected: dict[str, int]) -> None:
        """The tick's state as the qubot published it (a `robot.runtime.Snapshot`), unvalidated."""
        self.on_state(
            _Tick(self.qubot, seq, time.time_ns(), snap.cell, status, snap.task_id, snap.goal, self.world, rejected)
        )

    def on_state(self, state: rm.StateLike) -> None:
        try:
            self._pose.put(rm.encode(rm.pose_stamped(state)))
            due = self._last_diag_ns is None or state.stamp_ns - self._last_diag_ns >= rm.DIAGNOSTICS_PERIOD_NS
            if due or state.status == "offline":
                self._diagnostics.put(rm.encode(rm.diagnostics(state, self.fleet)))
                self._last_diag_ns = state.stamp_ns
        except Exception:  # the ROS view must never cost the robot its tick
            log.exception("ROS 2 state of %s not published", state.id)

    def on_sample(self, s: Any) -> None:
        """A `robot.sensors.SensorSample` as the qubot published it."""
        pub = self._sensors.get(s.sensor)
        try:
            if pub is not None:
                pub.put(rm.encode(rm.magnetic_field(_Reading(time.time_ns(), s.field_t, s.noise_t))))
        except Exception:
            log.exception("ROS 2 reading of %s not published", self.qubot)

    def close(self) -> None:
        self._node.close()


class FleetRos2:
    """The mainframe's view: the map (latched) and a marker per qubot, twice a second.

    Its own subscriber keeps each qubot's latest state (the callback only stores the
    bytes); its own thread decodes them and publishes, so it touches nothing of the
    mainframe's and never calls zenoh inside a zenoh callback.
    """

    PERIOD_S = rm.MARKERS_PERIOD_NS / 1e9
    STALE_S = 5.0  # a qubot unheard this long (killed, cut off) is left out: its marker expires

    def __init__(self, session: Any, fleet: str, options: Ros2Options, world: Any) -> None:
        topics = rm.FleetTopics.of(fleet, options.distro)
        self._node = RosNode(session, options.domain, namespace(fleet), "mainframe")
        self._map = self._node.publisher(topics.map) if world is not None else None
        self._markers = self._node.publisher(topics.markers)
        if self._map is not None:
            self._map.put(rm.encode(rm.occupancy_grid(world, time.time_ns())))
        self._latest: dict[str, tuple[float, bytes]] = {}  # key -> (arrival, payload)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sub = session.declare_subscriber(Keys(fleet).all_states, self._on_state)
        self._thread = threading.Thread(target=self._run, name="ros2-fleet", daemon=True)
        self._thread.start()

    def _on_state(self, sample: Any) -> None:
        with self._lock:
            if len(self._latest) < 10_000 or str(sample.key_expr) in self._latest:
                self._latest[str(sample.key_expr)] = (time.monotonic(), sample.payload.to_bytes())

    def _run(self) -> None:
        while not self._stop.wait(self.PERIOD_S):
            now = time.monotonic()
            with self._lock:
                for key in [k for k, (t, _p) in self._latest.items() if now - t > self.STALE_S]:
                    del self._latest[key]
                raw = [payload for _t, payload in self._latest.values()]
            states = []
            for payload in raw:
                try:
                    states.append(decode(payload, m.QubotState))
                except DecodeError:
                    continue  # the mainframe counts bad states; the picture just skips them
            if states:
                self.on_fleet(states)

    def on_fleet(self, states: list[m.QubotState]) -> None:
        try:
            self._markers.put(rm.encode(rm.fleet_markers(states, time.time_ns())))
        except Exception:
            log.exception("ROS 2 fleet markers not published")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self._sub.undeclare()
        self._node.close()
