"""The qubot node: a `robot.QubotRuntime` on the mesh (`nodes/qubot.py` starts it).

Why so thin: every rule of the task protocol is in `robot.runtime` (testable without a
network); this module only moves messages.  One tick thread runs the robot at
`--rate`: deliver qcomm messages, tick the runtime, publish its events, sensor
readings and outgoing qcomm messages, then the QubotState.  `seq` of the state counts
up from 0 with no gaps: it is assigned only here, once per tick, whatever happens on
the query threads.  The `bid`, `bids` and `assign` queryables run on mesh.rpc.QueryServer
worker threads; bad input there is refused with `reply_err`, logged and counted, and
never touches the tick thread.

Shutdown (SIGINT/SIGTERM): the current tick finishes, a last state with status
`offline` goes out, the queryables and the liveliness token are undeclared, the
session closes, exit code 0.
"""

from __future__ import annotations

import logging
import queue
import time
from typing import Any

import numpy as np

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import ENCODING, DecodeError, decode
from qubot_fleet.contract.keys import BadKey, Keys, parse_key
from qubot_fleet.mesh.rpc import QueryServer, Rejections, publish
from qubot_fleet.mesh.session import MeshOptions, describe, open_when_reachable
from qubot_fleet.nodes.lifecycle import StopFlag
from qubot_fleet.nodes.qkd_files import KeyDump, load_preshared
from qubot_fleet.nodes.qubot_config import QubotConfig
from qubot_fleet.nodes.qubot_outbox import FinalOutbox
from qubot_fleet.nodes.qubot_position import PositionFile
from qubot_fleet.nodes.qubot_queries import QubotQueries
from qubot_fleet.nodes.qubot_state import StateEncoder
from qubot_fleet.nodes.qubot_traffic import TrafficLink
from qubot_fleet.nodes.ros2_bridge import open_ros2
from qubot_fleet.robot.decision import make_backend
from qubot_fleet.robot.mqcu import Qubot, planted_field
from qubot_fleet.robot.runtime import EventOut, QubotRuntime
from qubot_fleet.robot.sensors import SensorSample
from qubot_fleet.robot.tasks.base import Incoming, Outgoing
from qubot_fleet.robot.tasks.qkd.keys import keystore
from qubot_fleet.robot.traffic import TrafficClient, joint_solver
from qubot_fleet.world.grid import Cell, load_world

log = logging.getLogger("qubot_fleet.qubot")

__all__ = ["QubotNode"]

HEARTBEAT_S = 2.0


class QubotNode:
    """The wires around one runtime; `run` blocks until the stop flag is set."""

    def __init__(self, config: QubotConfig) -> None:
        self.config = config
        self.keys = Keys(config.fleet)
        self.keys.qubot_token(config.qubot_id)  # validates the id
        world = load_world(config.world)
        self.boot_ns = m.now_ns()
        self.position = PositionFile(config.position_file, world) if config.position_file else None
        resumed = self.position.load() if self.position is not None else None
        start = resumed or (world.start if config.start is None else config.start)
        field = planted_field(world, config.anomalies, config.site_seed)
        backend = make_backend(config.backend, np.random.default_rng([config.seed, 0xB4C]))
        self.robot = Qubot(
            world,
            start,
            seed=config.seed,
            field=field,
            depolarizing=config.depolarizing,
            noise=config.noise,
            backend=backend,
        )
        # a progress event at least every HEARTBEAT_S while a task runs (the mainframe's
        # progress deadline is several times longer)
        self.runtime = QubotRuntime(
            config.qubot_id, self.robot, heartbeat_ticks=round(HEARTBEAT_S * config.rate_hz), tick_hz=config.rate_hz
        )
        self.queries = QubotQueries(config.qubot_id, self.runtime)
        self.moved_ns = self.boot_ns  # it entered its first cell when it started
        self._session: Any = None  # run()'s session, for the state published on a move
        self.rejections = Rejections(log)
        self.link = TrafficLink(config.qubot_id, world.name, self.keys, self.rejections)
        self.traffic: TrafficClient | None = None
        if config.traffic:
            self.traffic = TrafficClient(config.qubot_id, self.boot_ns, self.link.ask, time.monotonic_ns)
            self.traffic.solver = joint_solver(self.robot)
            self.robot.traffic = self.traffic
        self.robot.on_move = self._on_move
        if resumed is not None:
            log.info("qubot %s resumes at %s (%s)", config.qubot_id, list(resumed), config.position_file)
        if config.qkd_secret:
            for peer, secret in load_preshared(config.qkd_secret, config.qubot_id).items():
                keystore(self.robot).preshare(peer, secret)
        self.state_seq = 0
        self.event_seq = 0
        self.reading_seq = 0
        self.qcomm_seq = 0
        self._inbox: queue.Queue[Any] = queue.Queue(maxsize=10_000)
        self.key_dump = KeyDump.from_env(config.qubot_id)  # tests only (nodes.qkd_files)
        self._outbox: FinalOutbox | None = None  # final events until acknowledged (run() opens it)
        self._states = StateEncoder(config.qubot_id, self.robot.world.name, self.runtime.kinds)
        self._state_pub: Any = None  # the state key's publisher while run() has a session
        self.ros2: Any = None  # nodes.ros2_bridge.QubotRos2 while run() has a session and --ros2 is on

    # -- traffic (the tick thread) ---------------------------------------------------------------
    def _on_move(self, cell: Cell) -> None:
        """The moment the cell changes: stamp it, keep it on disk, tell the mesh."""
        self.moved_ns = m.now_ns()
        if self.position is not None:
            self.position.save(cell)
        if self._session is not None:
            self._publish_state(self._session)

    def _offer(self, cell: Cell) -> None:
        """A directive is obeyed only while idle: a running task has its own reply to follow."""
        if self.traffic is not None and self.runtime.snapshot().task_id is None:
            self.traffic.offer(cell)

    def on_qcomm(self, sample: Any) -> None:
        """Zenoh callback: only hand the sample over (never block or decode here)."""
        try:
            self._inbox.put_nowait((str(sample.key_expr), sample.payload.to_bytes()))
        except queue.Full:
            self.rejections.add("inbox-full", str(sample.key_expr), "qcomm inbox full; message dropped")

    # -- the tick thread -------------------------------------------------------------------------
    def _deliver_inbox(self) -> None:
        while True:
            try:
                key, raw = self._inbox.get_nowait()
            except queue.Empty:
                return
            try:
                parsed = parse_key(key)
                msg = decode(raw, m.QcommMessage)
            except (BadKey, DecodeError) as exc:
                self.rejections.add(getattr(exc, "reason", "bad-key"), key, str(exc))
                continue
            if msg.receiver != self.config.qubot_id or msg.sender != parsed.sender:
                self.rejections.add(
                    "qcomm-mismatch", key, f"sender/receiver {msg.sender}->{msg.receiver} disagree with the key"
                )
                continue
            self.runtime.deliver(
                Incoming(msg.sender, parsed.channel or msg.channel, msg.session, msg.seq, msg.body, msg.mac)
            )

    def _publish_event(self, session: Any, ev: EventOut) -> None:
        message = m.TaskEvent(
            task_id=ev.task_id,
            qubot=self.config.qubot_id,
            attempt=ev.attempt,
            event=ev.event,
            seq=self.event_seq,
            stamp_ns=m.now_ns(),
            cell=ev.cell,
            detail=ev.detail,
            result=ev.result,
            error=ev.error,
            progress=m.TaskProgress(**ev.progress) if ev.progress else None,
        )
        self.event_seq += 1

        def put(event: m.TaskEvent) -> None:
            publish(session, self.keys.qubot_event(self.config.qubot_id), event)

        if ev.event in m.FINAL_STATES and self._outbox is not None:
            self._outbox.send(message, put, time.monotonic())  # kept and put again until acknowledged
        else:
            put(message)
        if ev.event in m.FINAL_STATES:
            log.info("task %s attempt %d %s%s", ev.task_id, ev.attempt, ev.event, f": {ev.error}" if ev.error else "")

    def _publish_reading(self, session: Any, s: SensorSample, task_id: str | None) -> None:
        publish(
            session,
            self.keys.qubot_sensor(self.config.qubot_id, s.sensor),
            m.SensorReading(
                qubot=self.config.qubot_id,
                sensor=s.sensor,
                seq=self.reading_seq,
                stamp_ns=m.now_ns(),
                cell=s.cell,
                value=s.value,
                unit=s.unit,
                field_t=s.field_t,
                noise_t=s.noise_t,
                task_id=task_id,
            ),
        )
        if self.ros2 is not None:
            self.ros2.on_sample(s)
        self.reading_seq += 1

    def _publish_outgoing(self, session: Any, o: Outgoing) -> None:
        try:
            key = self.keys.qcomm(self.config.qubot_id, o.to, o.channel)
        except BadKey as exc:
            log.warning("executor message not sent: %s", exc)
            return
        publish(
            session,
            key,
            m.QcommMessage(
                sender=self.config.qubot_id,
                receiver=o.to,
                channel=o.channel,
                session=o.session,
                seq=self.qcomm_seq,
                stamp_ns=m.now_ns(),
                body=o.body,
                mac=getattr(o, "mac", None),
            ),
        )
        self.qcomm_seq += 1

    def _publish_state(self, session: Any, status: str | None = None) -> None:
        """The tick's QubotState, through the state key's publisher (nodes.qubot_state: no model)."""
        snap = self.runtime.snapshot()
        payload = self._states.encode(
            self.state_seq,
            m.now_ns(),
            snap.cell,
            status or snap.status,
            snap.task_id,
            snap.goal,
            self.rejections.snapshot(),
            self.robot.mqcu.decision.stats(),
            self.moved_ns,
            self.boot_ns,
            self.traffic.state_view() if self.traffic is not None else None,
        )
        if self._state_pub is not None:
            self._state_pub.put(payload, encoding=ENCODING)
        else:
            session.put(self.keys.qubot_state(self.config.qubot_id), payload, encoding=ENCODING)
        if self.ros2 is not None:
            self.ros2.on_tick(self.state_seq, snap, status or snap.status, self.rejections.snapshot())
        self.state_seq += 1

    def tick(self, session: Any) -> None:
        """One tick; whatever goes wrong in it, the state message still goes out."""
        try:
            self._deliver_inbox()
            self.link.take(self._offer)
            task_id = self.runtime.snapshot().task_id
            out = self.runtime.tick()
            for ev in self.runtime.drain_events():
                self._publish_event(session, ev)
            if self._outbox is not None:
                self._outbox.tick(
                    lambda e: publish(session, self.keys.qubot_event(self.config.qubot_id), e), time.monotonic()
                )
            for s in out.readings:
                self._publish_reading(session, s, task_id)
            for o in out.outbox:
                self._publish_outgoing(session, o)
            self.key_dump.update(keystore(self.robot))
        except Exception:  # a bug here must not stop the robot or gap the state stream
            log.exception("tick %d failed", self.state_seq)
        self._publish_state(session)

    def _await_listener(self, publisher: Any, stop: StopFlag, timeout: float = 1.0) -> None:
        """Hold the first state until a subscriber for it is known (bounded), so a recorder
        that is already up sees seq 0: a put made before the router has told this new
        session about the subscriber would be lost, and the recording would start at seq 1."""
        deadline = time.monotonic() + timeout
        while not publisher.matching_status.matching and time.monotonic() < deadline and not stop.is_set():
            stop.wait(0.01)

    def run(self, mesh: MeshOptions, stop: StopFlag) -> int:
        cfg = self.config
        period = 1.0 / cfg.rate_hz
        session = open_when_reachable(mesh, stop, log.warning)
        if session is None:
            return 0
        with session:
            token = session.liveliness().declare_token(self.keys.qubot_token(cfg.qubot_id))
            qid = cfg.qubot_id
            served = (
                (self.keys.qubot_bid(qid), self.queries.bid, m.TaskRecord, "bid"),
                (self.keys.qubot_bids(qid), self.queries.bids, m.BidRequest, "bids"),
                (self.keys.qubot_assign(qid), self.queries.assign, m.Assignment, "assign"),
            )
            servers = [
                QueryServer(session, key, handler, model, self.rejections, name=f"{qid} {what}")
                for key, handler, model, what in served
            ]
            sub = session.declare_subscriber(self.keys.qcomm_to(cfg.qubot_id), self.on_qcomm)
            directives = session.declare_subscriber(self.keys.qubot_traffic(cfg.qubot_id), self.link.on_directive)
            self._session = self.link.session = session
            self._outbox = FinalOutbox(session, self.keys)
            self.ros2 = open_ros2(session, cfg.fleet, cfg.qubot_id, cfg.ros2, self.robot.world.name)
            log.info(
                "qubot %s at cell %s on %s, %g Hz, seed %d (%s)",
                cfg.qubot_id,
                list(self.robot.cell),
                self.robot.world.name,
                cfg.rate_hz,
                cfg.seed,
                describe(mesh),
            )
            print(f"qubot {cfg.qubot_id} ready", flush=True)
            self._state_pub = session.declare_publisher(self.keys.qubot_state(cfg.qubot_id))
            self._await_listener(self._state_pub, stop)
            next_t = time.monotonic()
            try:
                while not stop.is_set():
                    self.tick(session)
                    next_t = max(next_t + period, time.monotonic() - period)
                    stop.wait(max(0.0, next_t - time.monotonic()))
            finally:
                self.runtime.shutdown()
                for ev in self.runtime.drain_events():
                    self._publish_event(session, ev)
                self._publish_state(session, status="offline")
                self._state_pub.undeclare()
                self._state_pub = None
                self._outbox.close()
                for server in servers:
                    server.close()
                self._session = self.link.session = None
                directives.undeclare()
                sub.undeclare()
                if self.ros2 is not None:
                    self.ros2.close()
                token.undeclare()
        log.info(
            "qubot %s stopped on %s after %d ticks; rejected %s; tasks %s",
            cfg.qubot_id,
            stop.signal_name or "request",
            self.state_seq,
            self.rejections.snapshot() or "none",
            self.runtime.counts,
        )
        return 0
