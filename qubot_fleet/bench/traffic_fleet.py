"""The fleet's own traffic rules, measured on real processes: a lifelong navigate stream.

A router, a recording mainframe and N qubot processes on one map, each qubot at its own
seeded start. Each qubot is given a navigate task to a seeded random goal, and a new
one whenever its last ended, for `seconds`; optionally one qubot is SIGKILLed midway.
Then the stream stops, the open tasks are waited for (bounded), the fleet stops, and
the recording is read back: `replay check`'s verdict (conflicts must be 0) and each
task's result give the figures the reference planners are compared on (bench.traffic).
"""

from __future__ import annotations

import os
import queue
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes, qubot_ids
from qubot_fleet.ops.launcher import Fleet
from qubot_fleet.ops.supervisor import free_port
from qubot_fleet.world.grid import Cell, World, load_world

__all__ = ["FleetTrafficRun", "run_fleet_traffic", "seeded_starts"]


@dataclass
class FleetTrafficRun:
    map: str
    qubots: int
    seconds: float
    seed: int
    killed: str | None = None
    submitted: int = 0
    completed: int = 0
    failed: int = 0
    canceled: int = 0
    unfinished: int = 0
    waited_s: list[float] = field(default_factory=list)
    vertex_conflicts: int = 0
    swaps: int = 0
    waits_recorded: int = 0
    recording: str = ""
    failures: dict[str, int] = field(default_factory=dict)  # error text's head -> count
    schedule: dict[str, int] = field(default_factory=dict)  # the schedule's counters at the end
    start_seconds: float = 0.0

    @property
    def throughput(self) -> float:
        """Goals reached per qubot per minute of the stream."""
        return self.completed / max(1, self.qubots) / (self.seconds / 60.0)

    @property
    def mean_wait_s(self) -> float:
        return float(np.mean(self.waited_s)) if self.waited_s else 0.0


def seeded_starts(world: World, n: int, seed: int) -> list[Cell]:
    free = world.free_cells()
    if n > len(free):
        raise ValueError(f"{n} qubots do not fit on the {len(free)} free cells of {world.name}")
    rng = np.random.default_rng([seed, 0x57A7])
    return [free[int(i)] for i in rng.choice(len(free), n, replace=False)]


def run_fleet_traffic(
    world_name: str,
    n: int,
    seconds: float,
    seed: int,
    run_dir: Path,
    *,
    kill_at: float | None = None,
    patience: float = 30.0,
    drain_s: float = 90.0,
    progress: Callable[[str], None] | None = None,
) -> FleetTrafficRun:
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.codec import DecodeError, decode
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.contract.traffic import TrafficTable
    from qubot_fleet.mesh import rpc
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.recording.reader import Recording
    from qubot_fleet.recording.traffic_check import check_recording

    say = progress or (lambda _t: None)
    world = load_world(world_name)
    fleet_name = f"traffic{n}"
    keys = Keys(fleet_name)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    tag = f"{os.getpid()}-{time.time_ns() // 1_000_000}"
    run_dir.mkdir(parents=True, exist_ok=True)
    ids = qubot_ids(n)
    starts = dict(zip(ids, seeded_starts(world, n, seed)))
    record = run_dir / f"traffic-{tag}.mcap"
    plan = FleetPlan(
        fleet=fleet_name,
        qubots=n,
        world=world_name,
        endpoint=endpoint,
        db=run_dir / f"traffic-{tag}.db",
        record=record,
        qnet=False,
        seed=seed,
        starts=starts,
    )
    result = FleetTrafficRun(world_name, n, seconds, seed, recording=str(record))
    free = world.free_cells()
    rng = np.random.default_rng([seed, 0x60A1])
    with Fleet(plan_processes(plan, world), run_dir / f"logs-{tag}", restart="never", grace=20.0) as fl:
        t0 = time.monotonic()
        say(f"starting {n} qubots on {world_name}")
        fl.up(ready_timeout=120.0)
        result.start_seconds = time.monotonic() - t0
        arrivals: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
            sub = session.declare_subscriber(keys.all_tasks, lambda s: arrivals.put(s.payload.to_bytes()))
            open_task: dict[str, str] = {}  # qubot -> its task not yet final
            finals: dict[str, m.TaskRecord] = {}
            alive = set(ids)
            t_start = time.monotonic()
            last_say = 0.0
            while True:
                now = time.monotonic() - t_start
                streaming = now < seconds
                if kill_at is not None and result.killed is None and now >= kill_at:
                    result.killed = ids[len(ids) // 2]
                    fl.child(result.killed).signal(signal.SIGKILL)
                    alive.discard(result.killed)
                    say(f"SIGKILL {result.killed}")
                    held = open_task.get(result.killed)
                    if held is not None:  # pinned to a dead qubot: an operator cancels it
                        try:
                            rpc.call(session, keys.mainframe_cancel(held), m.TaskRecord, timeout=5.0)
                        except (rpc.NoReply, rpc.RequestError) as exc:
                            say(f"cancel of {held} refused: {exc}")
                while True:
                    try:
                        rec = decode(arrivals.get_nowait(), m.TaskRecord)
                    except queue.Empty:
                        break
                    except DecodeError:
                        continue
                    if rec.state in m.FINAL_STATES and rec.task_id not in finals:
                        finals[rec.task_id] = rec
                        for q, t in list(open_task.items()):
                            if t == rec.task_id:
                                del open_task[q]
                for q in sorted(alive - set(open_task)) if streaming else []:
                    goal = free[int(rng.integers(len(free)))]
                    req = m.TaskRequest(
                        request_id=f"traffic-{tag}-{result.submitted}",
                        kind="navigate",
                        params={"goal": [goal[0], goal[1]], "patience": patience},
                        qubot=q,
                    )
                    try:
                        rec = rpc.call(session, keys.mainframe_submit, m.TaskRecord, req, timeout=5.0)
                    except (rpc.NoReply, rpc.RequestError) as exc:
                        say(f"submit for {q} refused: {exc}")
                        continue
                    open_task[q] = rec.task_id
                    result.submitted += 1
                waiting = {q: t for q, t in open_task.items() if q in alive}
                if not streaming and (not waiting or now > seconds + drain_s):
                    break
                if now - last_say > 1.0:
                    last_say = now
                    done = sum(r.state == "completed" for r in finals.values())
                    say(f"{now:5.0f} s: {done} goals reached, {len(open_task)} tasks open")
                time.sleep(0.05)
            try:
                table = rpc.call(session, keys.mainframe_traffic_table, TrafficTable, timeout=5.0)
                result.schedule = dict(table.counts)
            except (rpc.NoReply, rpc.RequestError):
                pass
            sub.undeclare()
        for rec in finals.values():
            res = rec.result or {}
            if rec.state == "completed":
                result.completed += 1
            elif rec.state == "canceled":
                result.canceled += 1
            elif rec.state == "failed":
                result.failed += 1
                head = (rec.error or "?").split(":")[0][:60]
                result.failures[head] = result.failures.get(head, 0) + 1
            if "waited_s" in res:
                result.waited_s.append(float(res["waited_s"]))
        result.unfinished = result.submitted - len(finals)
    with Recording(str(record)) as rec_file:
        verdict = check_recording(rec_file)
    result.vertex_conflicts = len(verdict.verdict.conflicts)
    result.swaps = len(verdict.verdict.swaps)
    result.waits_recorded = len(verdict.verdict.waits)
    return result
