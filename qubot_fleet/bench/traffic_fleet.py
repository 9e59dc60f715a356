"""The fleet's own traffic rules, measured on real processes: a lifelong navigate stream.

A router, a recording mainframe and N qubot processes on one map, each qubot at its own
seeded start. Each qubot is given a navigate task to a seeded random goal, and a new
one whenever its last ended, for `seconds`; optionally one qubot is SIGKILLed midway.
Then the stream stops, the open tasks are waited for (bounded), the fleet stops, and
the recording is read back: `replay check`'s verdict (conflicts must be 0) and each
task's result give the figures the reference planners are compared on (bench.traffic).
"""

from __future__ import annotations

import queue
import signal
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.bench import fleet_runner
from qubot_fleet.ops.fleet_plan import qubot_ids
from qubot_fleet.progress import Progress, status_line
from qubot_fleet.world.grid import Cell, World, load_world

__all__ = ["FleetTrafficRun", "random_goals", "run_fleet_traffic", "seeded_starts"]


@dataclass
class FleetTrafficRun:
    map: str
    qubots: int
    seconds: float
    seed: int
    killed: str | None = None
    submitted: int = 0
    unfinished: int = 0
    lifelong: dict[str, Any] = field(default_factory=dict)  # the stream's ends: completed, failed, waits
    makespan_s: float | None = None  # the batch: until the last of one goal each arrived
    following: int = 0  # entries less than one tick behind the previous holder
    vertex_conflicts: int = 0
    swaps: int = 0
    waits_recorded: int = 0
    recording: str = ""
    schedule: dict[str, int] = field(default_factory=dict)  # the schedule's counters at the end
    start_seconds: float = 0.0

    @property
    def completed(self) -> int:
        return int(self.lifelong.get("completed", 0))

    @property
    def failures(self) -> dict[str, int]:
        return dict(self.lifelong.get("failures", {}))

    @property
    def waited_s(self) -> list[float]:
        return list(self.lifelong.get("waited_s", []))

    def throughput(self, moving: int | None = None) -> float:
        """Goals reached per moving qubot per minute of the stream."""
        return self.completed / max(1, moving or self.qubots) / (self.seconds / 60.0)

    @property
    def mean_wait_s(self) -> float:
        return float(np.mean(self.waited_s)) if self.waited_s else 0.0


def seeded_starts(world: World, n: int, seed: int) -> list[Cell]:
    free = world.free_cells()
    if n > len(free):
        raise ValueError(f"{n} qubots do not fit on the {len(free)} free cells of {world.name}")
    rng = np.random.default_rng([seed, 0x57A7])
    return [free[int(i)] for i in rng.choice(len(free), n, replace=False)]


GoalFn = Callable[[int, int, Cell], tuple[Cell, int]]  # (agent, draw, here) -> (goal, next draw)


def random_goals(world: World, seed: int) -> GoalFn:
    free = world.free_cells()

    def goal(agent: int, k: int, here: Cell) -> tuple[Cell, int]:
        rng = np.random.default_rng([seed, 0x60A1, agent, k])
        while True:
            g = free[int(rng.integers(len(free)))]
            k += 1
            if g != here:
                return g, k

    return goal


def run_fleet_traffic(
    world_name: str,
    n: int,
    seconds: float,
    seed: int,
    run_dir: Path,
    *,
    starts: Sequence[Cell] | None = None,
    next_goal: GoalFn | None = None,
    stopped: Collection[int] = (),
    batch_goals: Sequence[Cell | None] | None = None,
    batch_limit_s: float = 120.0,
    kill_at: float | None = None,
    patience: float = 30.0,
    drain_s: float = 90.0,
    progress: Progress | None = None,
) -> FleetTrafficRun:
    """The fleet on a lifelong stream for `seconds` (agent i is qubot i + 1, its k-th goal
    `next_goal(i, k, here)`), then, with `batch_goals`, one goal each until all arrive."""
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.recording.reader import Recording
    from qubot_fleet.recording.traffic_check import check_recording

    say = status_line(progress)
    world = load_world(world_name)
    goal_of = next_goal or random_goals(world, seed)
    tag = fleet_runner.run_tag()
    run_dir.mkdir(parents=True, exist_ok=True)
    ids = qubot_ids(n)
    cells = list(starts) if starts is not None else seeded_starts(world, n, seed)
    plan = fleet_runner.bench_plan("traffic", n, run_dir, world_name, tag=tag, seed=seed, starts=dict(zip(ids, cells)))
    endpoint, record = plan.endpoint, plan.record
    result = FleetTrafficRun(world_name, n, seconds, seed, recording=str(record))
    with fleet_runner.bench_fleet(plan, world, run_dir / f"logs-{tag}") as fl:
        say(f"starting {n} qubots on {world_name}")
        result.start_seconds = fleet_runner.start_fleet(fl, 120.0)
        for i in stopped:  # dead from the start: they hold their cells
            fl.child(ids[i]).signal(signal.SIGKILL)
        with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
            stream = _Stream(session, plan.fleet, tag, patience, result)
            alive = {q for i, q in enumerate(ids) if i not in stopped}
            here = dict(zip(ids, cells))
            draws = dict.fromkeys(ids, 0)
            t_start = time.monotonic()
            last_say = 0.0
            while True:
                now = time.monotonic() - t_start
                if kill_at is not None and result.killed is None and now >= kill_at:
                    result.killed = sorted(alive)[len(alive) // 2]
                    fl.child(result.killed).signal(signal.SIGKILL)
                    alive.discard(result.killed)
                    say(f"SIGKILL {result.killed}")
                    stream.cancel(result.killed)  # pinned to a dead qubot: an operator cancels it
                for rec in stream.take():
                    if rec.qubot in here and isinstance((rec.result or {}).get("cell"), list):
                        here[rec.qubot] = (int(rec.result["cell"][0]), int(rec.result["cell"][1]))
                if now < seconds:
                    for q in sorted(alive - set(stream.open)):
                        goal, draws[q] = goal_of(ids.index(q), draws[q], here[q])
                        stream.submit(q, goal, say)
                elif not any(q in alive for q in stream.open) or now > seconds + drain_s:
                    break
                if now - last_say > 1.0:
                    last_say = now
                    say(f"{now:5.0f} s: {stream.completed} goals reached, {len(stream.open)} tasks open")
                time.sleep(0.05)
            result.lifelong = stream.tally()
            if batch_goals is not None:
                result.makespan_s = _batch(stream, ids, alive, batch_goals, batch_limit_s, say)
            result.schedule = stream.schedule_counts()
            stream.close()
        result.unfinished = result.submitted - stream.ended
    with Recording(str(record)) as rec_file:
        verdict = check_recording(rec_file)
    result.vertex_conflicts = len(verdict.verdict.conflicts)
    result.swaps = len(verdict.verdict.swaps)
    result.waits_recorded = len(verdict.verdict.waits)
    result.following = _close_follows(verdict.verdict.occupancy.intervals)
    return result


def _batch(
    stream: _Stream,
    ids: list[str],
    alive: set[str],
    goals: Sequence[Cell | None],
    limit_s: float,
    say: Callable[[str], None],
) -> float | None:
    """One goal per live qubot at once; seconds until the last arrived (None: not all did)."""
    t0 = time.monotonic()
    mine = {}
    for q, goal in zip(ids, goals):
        if goal is not None and q in alive:
            mine[q] = stream.submit(q, goal, say)
    say(f"batch: {len(mine)} goals")
    while time.monotonic() - t0 < limit_s and any(stream.state(t) is None for t in mine.values() if t):
        stream.take()
        time.sleep(0.05)
    states = [stream.state(t) for t in mine.values() if t]
    last = max((stream.final_at.get(t, 0.0) for t in mine.values() if t), default=t0)
    return last - t0 if states and all(s == "completed" for s in states) else None


def _close_follows(intervals: Sequence[Any], within_ns: int = 100_000_000) -> int:
    """Entries into a cell less than one tick after its previous holder left it: how
    close behind one another the fleet's qubots follow (the rules forbid the same tick)."""
    by_cell: dict[Cell, list[Any]] = {}
    for iv in intervals:
        by_cell.setdefault(iv.cell, []).append(iv)
    count = 0
    for ivs in by_cell.values():
        ivs.sort(key=lambda iv: iv.enter_ns)
        for a, b in zip(ivs, ivs[1:]):
            if a.qubot != b.qubot and 0 <= b.enter_ns - a.leave_ns < within_ns:
                count += 1
    return count


class _Stream:
    """The client side of a run: pinned navigate tasks submitted, their ends collected."""

    def __init__(self, session: Any, fleet: str, tag: str, patience: float, result: FleetTrafficRun) -> None:
        from qubot_fleet.contract.keys import Keys

        self.session, self.keys, self.tag, self.patience, self.result = session, Keys(fleet), tag, patience, result
        self._arrivals: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._sub = session.declare_subscriber(self.keys.all_tasks, lambda s: self._arrivals.put(s.payload.to_bytes()))
        self.open: dict[str, str] = {}  # qubot -> its task not yet final
        self.finals: dict[str, Any] = {}
        self.final_at: dict[str, float] = {}
        self.completed = 0
        self.ended = 0

    def submit(self, qubot: str, goal: Cell, say: Callable[[str], None]) -> str | None:
        from qubot_fleet.contract import messages as m
        from qubot_fleet.mesh import rpc

        req = m.TaskRequest(
            request_id=f"traffic-{self.tag}-{self.result.submitted}",
            kind="navigate",
            params={"goal": [goal[0], goal[1]], "patience": self.patience},
            qubot=qubot,
        )
        try:
            rec = rpc.call(self.session, self.keys.mainframe_submit, m.TaskRecord, req, timeout=5.0)
        except (rpc.NoReply, rpc.RequestError) as exc:
            say(f"submit for {qubot} refused: {exc}")
            return None
        self.open[qubot] = rec.task_id
        self.result.submitted += 1
        return str(rec.task_id)

    def cancel(self, qubot: str) -> None:
        from qubot_fleet.contract import messages as m
        from qubot_fleet.mesh import rpc

        task = self.open.get(qubot)
        if task is not None:
            try:
                rpc.call(self.session, self.keys.mainframe_cancel(task), m.TaskRecord, timeout=5.0)
            except (rpc.NoReply, rpc.RequestError):
                pass

    def take(self) -> list[Any]:
        from qubot_fleet.contract import messages as m
        from qubot_fleet.contract.codec import DecodeError, decode

        out: list[Any] = []
        while True:
            try:
                rec = decode(self._arrivals.get_nowait(), m.TaskRecord)
            except queue.Empty:
                return out
            except DecodeError:
                continue
            if rec.state in m.FINAL_STATES and rec.task_id not in self.finals:
                self.finals[rec.task_id] = rec
                self.final_at[rec.task_id] = time.monotonic()
                self.ended += 1
                self.completed += rec.state == "completed"
                if self.open.get(rec.qubot or "") == rec.task_id:
                    del self.open[rec.qubot or ""]
                out.append(rec)

    def state(self, task_id: str) -> str | None:
        rec = self.finals.get(task_id)
        return None if rec is None else str(rec.state)

    def tally(self) -> dict[str, Any]:
        """The lifelong phase's ends, counted before any batch task is sent."""
        out: dict[str, Any] = {"completed": 0, "failed": 0, "canceled": 0, "waited_s": [], "failures": {}}
        for rec in self.finals.values():
            res = rec.result or {}
            out[rec.state] = out.get(rec.state, 0) + 1
            if rec.state == "failed":
                head = (rec.error or "?").split(":")[0][:60]
                out["failures"][head] = out["failures"].get(head, 0) + 1
            if "waited_s" in res:
                out["waited_s"].append(float(res["waited_s"]))
        return out

    def schedule_counts(self) -> dict[str, int]:
        from qubot_fleet.contract.traffic import TrafficTable
        from qubot_fleet.mesh import rpc

        try:
            return dict(rpc.call(self.session, self.keys.mainframe_traffic_table, TrafficTable, timeout=5.0).counts)
        except (rpc.NoReply, rpc.RequestError):
            return {}

    def close(self) -> None:
        self._sub.undeclare()
