"""The mainframe's own limit: one real mainframe under G load generators standing in for N qubots.

Why stand-ins: real qubot processes cost ~30 MB and a share of two cores each, so on
this machine the OS runs out before the mainframe does (docs/scaling.md). A load
generator (`bench/loadgen.py`) plays hundreds of qubots on one session, per the wire
contract, so what breaks first is the mainframe.

Per fleet size: a real router and a real mainframe as `launch` starts them (ledger and
MCAP recording; FleetPlan + plan_processes with no qubots), then G generators. Once the
mainframe sees every stand-in alive, the yardsticks are measured in the same run (a
bare subscriber process's states/s, the echo query round trip of `bench.sink`), then
the window: a steady seeded Poisson stream of `navigate` tasks submitted by this
process as a client (bench dispatch's submit, clock and percentiles), CPU of the
mainframe, the router and the generators apart. After it the generators stop (each
says how many states it sent per stand-in), then the mainframe finishes its file, which
is read back through `qubot_fleet.recording`: sent vs recorded, per stand-in.
"""

from __future__ import annotations

import os
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.bench.dispatch import Task, echo_round_trips, submit_retrying, task_goals
from qubot_fleet.bench.measure import CpuMeter, percentile, rss_bytes, uss_bytes
from qubot_fleet.contract.keys import fleet_key
from qubot_fleet.contract.messages import AWARDED_STATES
from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes
from qubot_fleet.ops.launcher import Fleet
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.supervisor import free_port
from qubot_fleet.progress import Progress, status_line

GOAL_P99_MS = 250.0  # the scale goal at 256 qubots, kept as the bar for every size
LOADGEN = "qubot_fleet.bench.loadgen"
SINK = "qubot_fleet.bench.sink"


@dataclass
class SizeRun:
    qubots: int
    generators: int
    seconds: float = 0.0
    start_s: float = 0.0  # generators started to every stand-in alive at the mainframe
    sent: int = 0
    recorded: int = 0
    window_missing: int = 0  # seqs missing among states stamped inside the window
    window_states: int = 0  # recorded states stamped inside the window
    bare_rate: float = float("nan")  # states/s a bare subscriber process received (yardstick)
    echo_ms: list[float] = field(default_factory=list)
    lag_ms: list[float] = field(default_factory=list)  # publish -> recorded, states of the window
    mainframe_cpu: float = 0.0  # cores, in the window
    router_cpu: float = 0.0
    generators_cpu: float = 0.0
    mainframe_uss0: int = 0  # before any stand-in
    mainframe_uss_w0: int = 0  # at the window's start: a loop that falls behind grows through it
    mainframe_uss: int = 0
    warmup_ms: float = float("nan")  # submit -> assigned of the one task before the window
    mainframe_rss: int = 0
    submitted: int = 0
    assigned_ms: list[float] = field(default_factory=list)
    states: dict[str, int] = field(default_factory=dict)
    submit_retries: int = 0
    submit_failed: int = 0  # submits never answered (every retry timed out)
    unreported: int = 0  # generators that gave no final count

    @property
    def lost(self) -> int:
        return max(0, self.sent - self.recorded)

    @property
    def state_rate(self) -> float:
        return self.window_states / self.seconds if self.seconds > 0 else float("nan")

    def cpu_per_kstates(self, cores: float) -> float:
        """Cores per 1,000 states/s (ms of CPU per second per 1,000 states/s)."""
        return cores / (self.state_rate / 1000.0) if self.state_rate > 0 else float("nan")

    @property
    def uss_per_qubot(self) -> float:
        return (self.mainframe_uss - self.mainframe_uss0) / self.qubots if self.qubots else float("nan")

    def p(self, q: float) -> float:
        return percentile(self.assigned_ms, q)

    @property
    def broken(self) -> bool:
        slow = bool(self.assigned_ms) and not self.p(99) < GOAL_P99_MS
        return self.lost > 0 or self.window_missing > 0 or slow or len(self.assigned_ms) < self.submitted


def read_recorded(
    path: Path, fleet: str, window_ns: tuple[int, int], lags_ms: list[float] | None = None
) -> tuple[dict[str, set[int]], int, int]:
    """Per stand-in the seqs recorded; and inside the window, the states and the seqs missing
    between each stand-in's first and last state stamped there (and into `lags_ms`, each
    one's publish-to-record time: a mainframe falling behind shows here first)."""
    from qubot_fleet.recording.reader import Recording

    prefix, seqs = fleet_key(fleet, "qubot/"), dict[str, set[int]]()
    inside: dict[str, list[int]] = {}
    with Recording(str(path)) as rec:
        for item in rec.messages(lambda c: c.key.startswith(prefix) and c.key.endswith("/state"), ordered=False):
            state = item.decoded()
            if not isinstance(state, dict) or "seq" not in state:
                continue
            qid = item.channel.key[len(prefix) : -len("/state")]
            seqs.setdefault(qid, set()).add(int(state["seq"]))
            if window_ns[0] <= int(state.get("stamp_ns", 0)) < window_ns[1]:
                inside.setdefault(qid, []).append(int(state["seq"]))
                if lags_ms is not None:
                    lags_ms.append((item.log_time - int(state["stamp_ns"])) / 1e6)
    states = sum(len(v) for v in inside.values())
    missing = sum(max(v) - min(v) + 1 - len(set(v)) for v in inside.values())
    return seqs, states, missing


def run_size(
    n: int,
    seconds: float,
    task_rate: float,
    generators: int,
    run_dir: Path,
    world_name: str = "rooms_with_corridor",
    seed: int = 0,
    ready_timeout: float = 180.0,
    progress: Progress | None = None,
) -> SizeRun:
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.codec import DecodeError, decode
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.world.grid import load_world

    say = status_line(progress)
    world = load_world(world_name)
    g = max(1, min(generators, n))
    fleet = f"mf{n}"
    keys = Keys(fleet)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    tag = f"{os.getpid()}-{time.time_ns() // 1_000_000}"
    record = run_dir / f"mainframe-{n}-{tag}.mcap"
    plan = FleetPlan(fleet=fleet, qubots=0, world=world_name, endpoint=endpoint, db=run_dir / f"mf-{n}-{tag}.db")
    plan.record, plan.qnet, plan.seed = record, False, seed
    specs = plan_processes(plan, world)
    shares = [n // g + (1 if i < n % g else 0) for i in range(g)]
    gens = []
    for i, count in enumerate(shares):
        first = 1 + sum(shares[:i])
        args = ["--fleet", fleet, "-e", endpoint, "--qubots", str(count), "--first", str(first), "--total", str(n)]
        args += ["--map", world_name, "--seed", str(seed)]
        specs.append(ProcessSpec(f"loadgen{i}", args, module=LOADGEN, ready="loadgen ready"))
        gens.append(f"loadgen{i}")
    r = SizeRun(qubots=n, generators=g)
    with Fleet(specs, run_dir / f"logs-{n}", restart="never", grace=20.0) as fl:
        fl.start(["router", "mainframe"])
        mf = fl.child("mainframe").pid or 0
        r.mainframe_uss0 = uss_bytes(mf)
        t0 = time.monotonic()
        say(f"{n} stand-ins: starting {g} generators")
        fl.start_all_then_wait(gens, ready_timeout=ready_timeout)
        with open_session(MeshOptions(mode="client", connect=[endpoint])) as session:
            live: queue.SimpleQueue[bytes] = queue.SimpleQueue()
            sub_state = session.declare_subscriber(keys.mainframe_state, lambda s: live.put(s.payload.to_bytes()))
            deadline, seen = time.monotonic() + ready_timeout, 0
            while time.monotonic() < deadline and seen < n:
                try:
                    seen = len(decode(live.get(timeout=1.0), m.MainframeState).qubots)
                except (queue.Empty, DecodeError):
                    continue
                say(f"{n} stand-ins: the mainframe sees {seen}")
            sub_state.undeclare()
            r.start_s = time.monotonic() - t0
            say("yardsticks: a bare subscriber, echo round trips")
            r.bare_rate = _bare_rate(fl, fleet, endpoint)
            echo = fl.spawn(
                ProcessSpec(
                    "echo", ["--mode", "echo", "--fleet", fleet, "-e", endpoint], module=SINK, ready="sink ready"
                ),
                30,
            )
            r.echo_ms = echo_round_trips(session, fleet, 100)
            fl.remove(echo)
            arrivals: queue.SimpleQueue[tuple[int, bytes]] = queue.SimpleQueue()
            sub = session.declare_subscriber(
                keys.all_tasks, lambda s: arrivals.put((time.time_ns(), s.payload.to_bytes()))
            )
            say(f"{n} stand-ins: a warm-up task (the first round sets up zenoh's routes to every bidder)")
            warm: dict[str, Task] = {}
            req = m.TaskRequest(request_id=f"mf-{tag}-warm", kind="navigate", params={"goal": list(world.goal)})
            ns = time.time_ns()
            got = _submit(session, keys.mainframe_submit, req, r)
            if got is not None:
                warm[got.task_id] = Task(submitted_ns=ns, task_id=got.task_id, state=got.state)
                until = time.monotonic() + 10.0
                while time.monotonic() < until and warm[got.task_id].assigned_ns is None:
                    _take(arrivals, warm, {}, decode, m.TaskRecord, DecodeError, timeout=0.05)
                r.warmup_ms = ((warm[got.task_id].assigned_ns or time.time_ns()) - ns) / 1e6
            r.mainframe_uss_w0 = uss_bytes(mf)
            meters = {name: CpuMeter(fl.child(name).pid or 0) for name in ["mainframe", "router", *gens]}
            for meter in meters.values():
                meter.start()
            rng = np.random.default_rng(seed)
            goals = task_goals(world, max(1, int(task_rate * seconds * 2) + 10), seed)
            tasks: dict[str, Task] = {}
            early: dict[str, int] = {}
            w0_ns, start = time.time_ns(), time.monotonic()
            due = start + float(rng.exponential(1.0 / task_rate)) if task_rate > 0 else float("inf")
            last_say = 0.0
            while (now := time.monotonic()) < start + seconds:
                if now >= due and r.submitted < len(goals):
                    goal = goals[r.submitted]
                    req = m.TaskRequest(
                        request_id=f"mf-{tag}-{r.submitted}", kind="navigate", params={"goal": list(goal)}
                    )
                    ns = time.time_ns()
                    rec = _submit(session, keys.mainframe_submit, req, r)
                    r.submitted += 1
                    if rec is not None:
                        tasks[rec.task_id] = Task(submitted_ns=ns, task_id=rec.task_id, state=rec.state)
                        if rec.task_id in early:
                            tasks[rec.task_id].assigned_ns = early.pop(rec.task_id)
                    due += float(rng.exponential(1.0 / task_rate))
                _take(arrivals, tasks, early, decode, m.TaskRecord, DecodeError, timeout=min(0.02, max(0.0, due - now)))
                if now - last_say > 0.5:
                    last_say = now
                    done = sum(1 for t in tasks.values() if t.state == "completed")
                    say(f"{n} stand-ins: {now - start:4.1f}/{seconds:g} s, {r.submitted} submitted, {done} completed")
            r.seconds = time.monotonic() - start
            w1_ns = time.time_ns()
            r.mainframe_cpu = meters["mainframe"].stop()
            r.router_cpu = meters["router"].stop()
            r.generators_cpu = sum(meters[name].stop() for name in gens)
            r.mainframe_uss, r.mainframe_rss = uss_bytes(mf), rss_bytes(mf)
            drain = time.monotonic() + 5.0  # let the last tasks be assigned and finish
            while time.monotonic() < drain and any(t.state not in m.FINAL_STATES for t in tasks.values()):
                _take(arrivals, tasks, early, decode, m.TaskRecord, DecodeError, timeout=0.05)
            sub.undeclare()
        say(f"{n} stand-ins: stopping the generators")
        fl.stop(order=gens)
        for name in gens:
            final = fl.child(name).last_json("loadgen-report ")
            if final is None or "sent" not in final:
                r.unreported += 1
                continue
            r.sent += sum(int(v) for v in final["sent"].values())
        fl.stop(order=["mainframe", "router"])
    say(f"{n} stand-ins: reading the recording back")
    seqs, r.window_states, r.window_missing = read_recorded(record, fleet, (w0_ns, w1_ns), r.lag_ms)
    r.recorded = sum(len(v) for v in seqs.values())
    for t in tasks.values():
        r.states[t.state] = r.states.get(t.state, 0) + 1
        if t.assigned_ns is not None:
            r.assigned_ms.append((t.assigned_ns - t.submitted_ns) / 1e6)
    return r


def _submit(session: Any, key: str, req: Any, r: SizeRun) -> Any:
    """The TaskRecord of a submit, or None when the mainframe never answered it (counted:
    a mainframe that cannot take a submit in 5 tries of 10 s is broken at this size)."""
    from qubot_fleet.mesh import rpc

    try:
        rec, retries = submit_retrying(session, key, req)
    except (rpc.NoReply, rpc.RequestError):
        r.submit_failed += 1
        return None
    r.submit_retries += retries
    return rec


def _take(
    arrivals: queue.SimpleQueue[tuple[int, bytes]],
    tasks: dict[str, Task],
    early: dict[str, int],
    decode: Callable[..., Any],
    model: type[Any],
    error: type[Exception],
    timeout: float,
) -> None:
    """Task records as they arrive: the first assigned-or-later stamp of each task, its latest state."""
    try:
        ns, raw = arrivals.get(timeout=timeout)
    except queue.Empty:
        return
    try:
        rec = decode(raw, model)
    except error:
        return
    t = tasks.get(rec.task_id)
    if t is None:
        if rec.state in AWARDED_STATES:
            early.setdefault(rec.task_id, ns)
        return
    if t.assigned_ns is None and rec.state in AWARDED_STATES:
        t.assigned_ns = ns
    t.state = rec.state


def _bare_rate(fl: Fleet, fleet: str, endpoint: str, seconds: float = 2.0) -> float:
    """States/s a bare subscriber process takes in from this fleet right now (a counting callback)."""
    bare = fl.spawn(
        ProcessSpec(
            "bare",
            ["--mode", "bare", "--fleet", fleet, "-e", endpoint, "--every", "0.2"],
            module=SINK,
            ready="sink ready",
        ),
        30,
    )
    try:
        first = bare.wait_json("sink-report ", timeout=10)
        time.sleep(seconds)
        last = bare.last_json("sink-report ") or first
        dt = float(last["t"]) - float(first["t"])
        return (int(last["received"]) - int(first["received"])) / dt if dt > 0 else float("nan")
    finally:
        fl.remove(bare)


def run_mainframe_bench(
    sizes: list[int],
    seconds: float,
    task_rate: float,
    generators: int,
    run_dir: Path,
    world_name: str = "rooms_with_corridor",
    seed: int = 0,
    progress: Progress | None = None,
) -> list[SizeRun]:
    return [run_size(n, seconds, task_rate, generators, run_dir, world_name, seed, progress=progress) for n in sizes]
