"""The qubot process on a real router; this test process plays the mainframe (mesh.rpc).

Seeds are pinned (--seed), so Durr-Hoyer draws and sensor noise repeat exactly; the
assertions are still the physics' (24 moves is the map's optimum, anomalies at the
planted dipole), not recorded outputs.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest
from conftest import wait_until

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import decode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc
from qubot_fleet.robot.mqcu import planted_field
from qubot_fleet.world.grid import load_world

KEYS = Keys("default")
WORLD = load_world("rooms_with_corridor")
# 3 cells of the start room's door row, then the corridor ring: 51 cells, 51 moves.
RING = (
    [(4, 3), (4, 2), (4, 1)]
    + [(r, 0) for r in range(4, -1, -1)]
    + [(0, c) for c in range(1, 13)]
    + [(r, 12) for r in range(1, 13)]
    + [(12, c) for c in range(11, -1, -1)]
    + [(r, 0) for r in range(11, 4, -1)]
)
ANOMALY_SEED = 5  # planted_field(WORLD, 1, 5) puts the dipole under (2, 12), on the ring


class Watch:
    """Collects decoded samples of one key expression (decoded off the zenoh thread)."""

    def __init__(self, session: Any, key: str, model: type) -> None:
        self.items: list[Any] = []
        self._raw: list[bytes] = []
        self._cond = threading.Condition()
        self._model = model
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: Any) -> None:
        with self._cond:
            self._raw.append(sample.payload.to_bytes())
            self._cond.notify_all()

    def snapshot(self) -> list[Any]:
        with self._cond:
            raw, self._raw = self._raw, []
        self.items.extend(decode(r, self._model) for r in raw)
        return self.items

    def wait(self, pred: Callable[[list[Any]], bool], timeout: float, what: str) -> list[Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            items = self.snapshot()
            if pred(items):
                return items
            with self._cond:
                self._cond.wait(0.05)
        raise AssertionError(f"timed out waiting for {what}; got {len(self.snapshot())} messages")


def record(task_id: str, kind: str, params: dict[str, Any]) -> m.TaskRecord:
    now = m.now_ns()
    return m.TaskRecord(
        task_id=task_id,
        request_id=f"r-{task_id}",
        kind=kind,
        params=params,
        state="queued",
        created_ns=now,
        updated_ns=now,
    )


def start_qubot(procs: Any, router: Any, qid: str, *extra: str) -> Any:
    """A qubot alone on its map (no mainframe here, so no traffic schedule to ask)."""
    child = procs.start("qubot", "--id", qid, "--traffic", "off", *extra, *router.mesh_args, name=qid)
    child.wait_for(f"qubot {qid} ready", timeout=20)
    return child


def wait_seen(session: Any, qid: str) -> None:
    """Wait until the qubot's queryables are reachable from this session."""
    deadline = time.monotonic() + 10
    rec = record("probe", "navigate", {"goal": [4, 4]})
    while time.monotonic() < deadline:
        if rpc.query(session, KEYS.qubot_bid(qid), m.Bid, rec, timeout=0.5):
            return
    raise AssertionError(f"{qid} bid queryable not reachable")


def final_event(events: Watch, task_id: str, timeout: float) -> m.TaskEvent:
    items = events.wait(
        lambda xs: any(e.task_id == task_id and e.event in m.FINAL_STATES for e in xs),
        timeout,
        f"final event of {task_id}",
    )
    return next(e for e in items if e.task_id == task_id and e.event in m.FINAL_STATES)


def test_navigate_bid_assign_complete(procs, router, session) -> None:
    start_qubot(procs, router, "q01", "--start", "4,4", "--rate", "25", "--seed", "3")
    states = Watch(session, KEYS.qubot_state("q01"), m.QubotState)
    events = Watch(session, KEYS.qubot_event("q01"), m.TaskEvent)
    wait_seen(session, "q01")

    rec = record("nav1", "navigate", {"goal": [8, 8]})
    bids = [r for r in rpc.query(session, KEYS.all_bids, m.Bid, rec, timeout=2) if r.ok]
    assert [b.value.qubot for b in bids] == ["q01"]
    assert bids[0].value.cost == pytest.approx(24.0)  # route 0 + 24 moves of work
    declined = rpc.call(session, KEYS.qubot_bid("q01"), m.Bid, record("k1", "navigate", {"goal": [1, 1]}))
    assert declined.declined and declined.cost is None and "blocked" in (declined.reason or "")

    ack = rpc.call(session, KEYS.qubot_assign("q01"), m.Ack, m.Assignment(task=rec, attempt=1))
    assert ack.accepted and not ack.duplicate
    again = rpc.call(session, KEYS.qubot_assign("q01"), m.Ack, m.Assignment(task=rec, attempt=1))
    assert again.accepted and again.duplicate

    done = final_event(events, "nav1", timeout=60)
    assert done.event == "completed", done.error
    assert done.result["moves"] == 24 and done.result["cell"] == [8, 8]
    assert done.result["oracle_queries"] >= 24  # at least one query per Durr-Hoyer decision
    kinds = [e.event for e in events.snapshot() if e.task_id == "nav1"]
    assert kinds[0] == "accepted" and kinds[1] == "started" and kinds[-1] == "completed"
    assert kinds.count("started") == 1  # the duplicate did not start a second run

    # a state message for every cell on the way: consecutive cells adjacent, 25 cells
    on_task = [s for s in states.snapshot() if s.task_id == "nav1"]
    after = states.wait(lambda xs: any(s.cell == (8, 8) for s in xs), 15, "state at the goal")
    trail = [(4, 4)] + [s.cell for s in on_task] + [next(s.cell for s in after if s.cell == (8, 8))]
    path = [c for i, c in enumerate(trail) if i == 0 or c != trail[i - 1]]
    assert path[0] == (4, 4) and path[-1] == (8, 8) and len(path) == 25
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(path, path[1:]))
    seqs = [s.seq for s in states.snapshot()]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))

    # after completion a repeat re-publishes the final event (a restarted mainframe catches up)
    n_before = len([e for e in events.snapshot() if e.event == "completed"])
    again = rpc.call(session, KEYS.qubot_assign("q01"), m.Ack, m.Assignment(task=rec, attempt=1))
    assert again.duplicate
    events.wait(lambda xs: len([e for e in xs if e.event == "completed"]) > n_before, 15, "re-published completion")


def test_survey_finds_planted_dipole_and_nothing_on_clean_field(procs, router, session) -> None:
    start_qubot(procs, router, "q01", "--rate", "50", "--seed", str(ANOMALY_SEED))
    start_qubot(
        procs,
        router,
        "q02",
        "--rate",
        "50",
        "--seed",
        str(ANOMALY_SEED),
        "--anomalies",
        "1",
        "--site-seed",
        str(ANOMALY_SEED),
    )
    events = Watch(session, KEYS.all_events, m.TaskEvent)
    readings = Watch(session, f"{KEYS.base}/qubot/*/sensor/*", m.SensorReading)
    wait_seen(session, "q01")
    wait_seen(session, "q02")
    dipole = planted_field(WORLD, 1, ANOMALY_SEED).dipoles[0]
    dipole_cell = (int(dipole.cell[0]), int(dipole.cell[1]))
    assert dipole_cell in RING  # else the pinned seed no longer plants it where this survey looks
    cells = [list(c) for c in RING]
    assert len(cells) >= 50
    for qid, tid in (("q01", "clean"), ("q02", "dirty")):
        ack = rpc.call(
            session,
            KEYS.qubot_assign(qid),
            m.Ack,
            m.Assignment(task=record(tid, "survey", {"cells": cells, "sensor": "squid"}), attempt=1),
        )
        assert ack.accepted, ack.reason
    clean = final_event(events, "clean", timeout=60)
    dirty = final_event(events, "dirty", timeout=60)
    assert clean.event == dirty.event == "completed", (clean.error, dirty.error)
    assert len(clean.result["readings"]) == len(dirty.result["readings"]) == len(cells)
    assert clean.result["anomalies"] == [] and clean.result["flagged"] == 0
    found = [tuple(c) for c in dirty.result["anomaly_cells"]]
    assert len(found) == 1  # one dipole, one connected anomaly
    assert max(abs(found[0][0] - dipole_cell[0]), abs(found[0][1] - dipole_cell[1])) <= 2
    # the threshold follows from a false-alarm rate per survey over the learned background
    assert dirty.result["false_alarm"] == 1e-3 and 3.5 < dirty.result["threshold_sigma"] < 6.0
    got = readings.wait(lambda xs: sum(1 for r in xs if r.task_id == "dirty") >= len(cells), 15, "sensor readings")
    assert {tuple(r.cell) for r in got if r.task_id == "dirty"} == set(RING)


def test_malformed_assignment_rejected_without_a_gap(procs, router, session) -> None:
    child = start_qubot(procs, router, "q01", "--rate", "20", "--seed", "1")
    states = Watch(session, KEYS.qubot_state("q01"), m.QubotState)
    wait_seen(session, "q01")
    key = KEYS.qubot_assign("q01")
    good = m.Assignment(task=record("nav2", "navigate", {"goal": [8, 8]}), attempt=1).model_dump(mode="json")
    bad_params = {**good, "task": {**good["task"], "params": {"goal": "north"}}}
    bodies = [
        b"not json",
        b"[1, 2]",
        b'{"task": 5, "attempt": 1}',
        b"",
        str(bad_params).encode(),
        __import__("json").dumps(bad_params).encode(),
        __import__("json").dumps({**good, "attempt": 0}).encode(),
    ]
    import zenoh

    for body in bodies:
        replies = list(session.get(key, zenoh.handlers.FifoChannel(16), payload=body, timeout=2))
        assert len(replies) == 1 and replies[0].err is not None, body
        err = decode(replies[0].err.payload, m.ErrorReply)
        assert err.error, body
    items = states.wait(lambda xs: len(xs) >= 10, 15, "states")
    seqs = [s.seq for s in items]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # no gap, no repeat
    assert all(s.status == "idle" for s in items)  # nothing was accepted
    # the qubot still takes a good assignment afterwards
    ack = rpc.call(session, key, m.Ack, m.Assignment.model_validate(good))
    assert ack.accepted
    assert child.proc.poll() is None
    assert "rejected" in child.output()


def test_sigterm_exits_cleanly_and_token_goes(procs, router, session) -> None:
    child = start_qubot(procs, router, "q01", "--rate", "10", "--seed", "2")
    states = Watch(session, KEYS.qubot_state("q01"), m.QubotState)
    changes: list[str] = []
    lock = threading.Lock()

    def on_token(sample: Any) -> None:
        with lock:
            changes.append(f"{sample.kind} {sample.key_expr}")

    sub = session.liveliness().declare_subscriber(KEYS.all_qubot_tokens, on_token, history=True)
    states.wait(lambda xs: len(xs) >= 3, 15, "states")
    with lock:
        assert any(c.startswith("SampleKind.PUT") and c.endswith("/q01") for c in changes), changes
    t0 = time.monotonic()
    child.signal(signal.SIGTERM)
    rc = child.proc.wait(timeout=5)
    elapsed = time.monotonic() - t0
    assert rc == 0 and elapsed < 2.0, (rc, elapsed, child.output())
    items = states.wait(lambda xs: xs[-1].status == "offline", 10, "offline state")
    seqs = [s.seq for s in items]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))

    def token_gone() -> bool:
        with lock:
            return any(c.startswith("SampleKind.DELETE") and c.endswith("/q01") for c in changes)

    wait_until(token_gone, 5, lambda: f"q01's token gone (changes: {changes})")
    sub.undeclare()
