"""Dispatch latency: submit-to-assigned and submit-to-completed through the real mainframe.

The fleet is what `qubot-fleet launch` starts (router, mainframe with ledger and
recording, N qubots; launcher `Fleet` + `plan_processes`). This process, a client,
submits `navigate` tasks to random free cells in a closed loop: at most `concurrency`
tasks in flight (default: one per qubot), the next one submitted as one finishes. So
the latency measured is the mainframe's (auction, assignment, events), not time spent
queued behind a fleet that is busy by construction. Times are this client's clock:
before the submit query leaves, and when the task's TaskRecord (published by the
mainframe on `qf/<fleet>/task/<id>` at every change) arrives in a new state.

The yardstick is a query round trip to a bare queryable process (`bench.sink --mode
echo`) on the same router, measured in the same run. The mainframe runs `--auction batch`
(one round prices every waiting task, one query per free qubot) or `single` (one auction
per task); the total cost of the assignments under both, on the same seeded goals, comes
from `dispatch_cost.replay_costs`.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qubot_fleet.bench import fleet_runner
from qubot_fleet.bench.measure import CpuMeter, percentile
from qubot_fleet.contract.keys import Keys
from qubot_fleet.contract.messages import AWARDED_STATES, FINAL_STATES
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.progress import Progress, status_line


@dataclass
class Task:
    submitted_ns: int
    task_id: str = ""
    assigned_ns: int | None = None
    final_ns: int | None = None
    state: str = "queued"


class ClosedLoop:
    """Which tasks hold a place in the fleet: at most `concurrency` at once.

    A task past `timeout_ns` counts as lost, but keeps its place (its qubot may still be
    driving it) until its final state or three timeouts, so no submit ever waits behind a
    fleet the bench itself filled: what is measured is the mainframe's latency, not a queue.
    """

    def __init__(self, concurrency: int, timeout_ns: int) -> None:
        self.concurrency = concurrency
        self.timeout_ns = timeout_ns
        self.in_flight: dict[str, int] = {}  # task id -> submitted ns
        self.overdue: set[str] = set()

    def room(self) -> bool:
        return len(self.in_flight) < self.concurrency

    def add(self, task_id: str, submitted_ns: int) -> None:
        self.in_flight[task_id] = submitted_ns

    def ended(self, task_id: str) -> None:
        self.in_flight.pop(task_id, None)
        self.overdue.discard(task_id)

    def check(self, now_ns: int) -> list[str]:
        """The tasks that became overdue now; drops those past three timeouts."""
        late = []
        for tid, ns in list(self.in_flight.items()):
            if now_ns - ns > self.timeout_ns and tid not in self.overdue:
                self.overdue.add(tid)
                late.append(tid)
            if now_ns - ns > 3 * self.timeout_ns:
                self.ended(tid)
        return late

    def waiting_on(self) -> int:
        """Tasks in flight the run still waits for (overdue ones do not hold it open)."""
        return len(self.in_flight) - len(self.overdue)


@dataclass
class DispatchRun:
    qubots: int
    tasks: int
    concurrency: int
    seconds: float = 0.0
    auction: str = "batch"
    assign_span_s: float = 0.0  # first submit to last assignment
    assigned_ms: list[float] = field(default_factory=list)
    steady_assigned_ms: list[float] = field(default_factory=list)  # after the opening burst
    completed_ms: list[float] = field(default_factory=list)
    states: dict[str, int] = field(default_factory=dict)
    timed_out: int = 0
    echo_ms: list[float] = field(default_factory=list)
    mainframe_cpu: float = 0.0
    start_seconds: float = 0.0
    submit_retries: int = 0  # submits the mainframe did not answer in time, sent again (same request id)

    @property
    def completed(self) -> int:
        return self.states.get("completed", 0)

    @property
    def tasks_per_s(self) -> float:
        return self.completed / self.seconds if self.seconds > 0 else float("nan")

    @property
    def assignments_per_s(self) -> float:
        return len(self.assigned_ms) / self.assign_span_s if self.assign_span_s > 0 else float("nan")


def task_goals(world, n: int, seed: int) -> list[tuple[int, int]]:  # world: a grid World
    """The seeded task stream: `n` navigate goals, random free cells."""
    rng = np.random.default_rng(seed)
    free = list(world.free_cells())
    return [free[int(i)] for i in rng.integers(0, len(free), size=n)]


def submit_retrying(session, key: str, req, tries: int = 5):  # -> (TaskRecord, retries)
    """Submit, and again with the same request id when the mainframe does not answer in
    time (a loaded machine): the retry returns the same task, never a second one."""
    from qubot_fleet.contract import messages as m
    from qubot_fleet.mesh import rpc

    for attempt in range(tries - 1):
        try:
            return rpc.call(session, key, m.TaskRecord, req, timeout=10.0), attempt
        except rpc.NoReply:
            continue
        except rpc.RequestError as exc:  # the mainframe's "timeout", or zenoh's own "Timeout"
            if exc.error != "timeout" and "Timeout" not in str(exc.detail):
                raise
    return rpc.call(session, key, m.TaskRecord, req, timeout=10.0), tries - 1


def echo_round_trips(session, fleet: str, n: int) -> list[float]:
    """Milliseconds per query to the echo queryable (first answer), `n` in a row."""
    import zenoh

    key = Keys(fleet).bench_echo
    out = []
    for i in range(n + 5):
        t0 = time.perf_counter()
        replies = list(session.get(key, zenoh.handlers.FifoChannel(4), payload=b"x" * 64, timeout=2.0))
        dt = (time.perf_counter() - t0) * 1e3
        if i >= 5 and replies:  # the first few set up routes
            out.append(dt)
    return out


def run_dispatch(
    n_qubots: int,
    n_tasks: int,
    run_dir: Path,
    rate: float = 10.0,
    concurrency: int | None = None,
    world_name: str = "rooms_with_corridor",
    seed: int = 0,
    task_timeout: float = 60.0,
    echo_queries: int = 200,
    ready_timeout: float = 300.0,
    progress: Progress | None = None,
    qubot_mode: str | None = None,
    auction: str = "batch",
) -> DispatchRun:
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.codec import DecodeError, decode
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.world.grid import load_world

    say = status_line(progress)
    world = load_world(world_name)
    run_tag = fleet_runner.run_tag()  # a kept run folder never replays old requests
    plan = fleet_runner.bench_plan("dispatch", n_qubots, run_dir, world_name, qubot_mode, run_tag, rate=rate, seed=seed)
    plan.extra_mainframe = ["--auction", auction]
    fleet_name, endpoint, keys = plan.fleet, plan.endpoint, Keys(plan.fleet)
    conc = concurrency or n_qubots
    result = DispatchRun(qubots=n_qubots, tasks=n_tasks, concurrency=conc, auction=auction)
    goals = task_goals(world, n_tasks, seed)
    with fleet_runner.bench_fleet(plan, world, run_dir / "logs") as fl:
        names = fleet_runner.qubot_specs(c.spec for c in fl.children)
        result.start_seconds = fleet_runner.start_fleet(fl, ready_timeout, say)
        echo_args = ["--mode", "echo", "--fleet", fleet_name, "-e", endpoint]
        echo = fl.spawn(ProcessSpec("echo", echo_args, module="qubot_fleet.bench.sink", ready="sink ready"))
        try:
            echo.wait_ready(30)
            arrivals: queue.SimpleQueue = queue.SimpleQueue()
            with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
                # zenoh thread: stamp and hand over, nothing else
                sub = session.declare_subscriber(
                    keys.all_tasks, lambda s: arrivals.put((time.time_ns(), s.payload.to_bytes()))
                )
                live: queue.SimpleQueue = queue.SimpleQueue()
                states = session.declare_subscriber(keys.mainframe_state, lambda s: live.put(s.payload.to_bytes()))
                deadline = time.monotonic() + 30
                while time.monotonic() < deadline:  # the mainframe sees every qubot before the first task
                    try:
                        st = decode(live.get(timeout=1.0), m.MainframeState)
                    except (queue.Empty, DecodeError):
                        continue
                    if len(st.qubots) >= n_qubots:
                        break
                say("yardstick: echo query round trips")
                result.echo_ms = echo_round_trips(session, fleet_name, echo_queries)
                meter = CpuMeter(fl.child("mainframe").pid or 0)
                meter.start()
                tasks: dict[str, Task] = {}
                early: dict[str, list[tuple[int, str]]] = {}
                loop = ClosedLoop(conc, int(task_timeout * 1e9))
                submitted = 0
                t_start = time.monotonic()
                last_progress = 0.0

                def note(task_id: str, ns: int, state: str) -> None:
                    t = tasks[task_id]
                    if t.assigned_ns is None and state in AWARDED_STATES:
                        t.assigned_ns = ns
                    if t.final_ns is None and state in FINAL_STATES:
                        t.final_ns, t.state = ns, state
                        loop.ended(task_id)

                while len(tasks) < n_tasks or loop.waiting_on():
                    while submitted < n_tasks and loop.room():
                        goal = goals[submitted]
                        req = m.TaskRequest(
                            request_id=f"bench-{run_tag}-{submitted}",
                            kind="navigate",
                            params={"goal": [int(goal[0]), int(goal[1])]},
                        )
                        ns = time.time_ns()
                        rec = submit_retrying(session, keys.mainframe_submit, req)
                        result.submit_retries += rec[1]
                        rec = rec[0]
                        tasks[rec.task_id] = Task(submitted_ns=ns, task_id=rec.task_id)
                        loop.add(rec.task_id, ns)
                        submitted += 1
                        for ens, state in early.pop(rec.task_id, []):
                            note(rec.task_id, ens, state)
                        note(rec.task_id, time.time_ns(), rec.state)
                    try:
                        ns, raw = arrivals.get(timeout=0.05)
                    except queue.Empty:
                        ns, raw = 0, b""
                    if raw:
                        try:
                            seen: m.TaskRecord | None = decode(raw, m.TaskRecord)
                        except DecodeError:
                            seen = None
                        if seen is not None:
                            if seen.task_id in tasks:
                                note(seen.task_id, ns, seen.state)
                            else:
                                early.setdefault(seen.task_id, []).append((ns, seen.state))
                    now_ns = time.time_ns()
                    for tid in loop.check(now_ns):
                        tasks[tid].state = "timeout"
                    now = time.monotonic()
                    if now - last_progress > 0.5:
                        last_progress = now
                        done = sum(1 for t in tasks.values() if t.final_ns is not None)
                        say(
                            f"{done}/{n_tasks} tasks done, {len(loop.in_flight)} in flight, {done / (now - t_start):.1f}/s"
                        )
                result.seconds = time.monotonic() - t_start
                result.mainframe_cpu = meter.stop()
                sub.undeclare()
                states.undeclare()
        finally:
            echo.stop()
        stamps = [t.assigned_ns for t in tasks.values() if t.assigned_ns is not None]
        if stamps:
            first = min(t.submitted_ns for t in tasks.values())
            result.assign_span_s = (max(stamps) - first) / 1e9
        for i, t in enumerate(tasks.values()):  # in submission order
            result.states[t.state] = result.states.get(t.state, 0) + 1
            if t.assigned_ns is not None:
                result.assigned_ms.append((t.assigned_ns - t.submitted_ns) / 1e6)
                if i >= conc:  # the first `conc` go out at once: a burst, measured as such
                    result.steady_assigned_ms.append(result.assigned_ms[-1])
            if t.final_ns is not None and t.state == "completed":
                result.completed_ms.append((t.final_ns - t.submitted_ns) / 1e6)
        result.timed_out = result.states.get("timeout", 0)
        say("stopping the fleet")
        fl.stop(order=[*names, "mainframe", "router"])
    return result


def pct(values: list[float], q: float) -> float:
    return percentile(values, q)


GOALS = {16: (50.0, 0.0), 256: (250.0, 100.0)}  # the scale goals: qubots -> (p99 ms, assignments/s at least)
SUMMARY_HEADERS = ("measure", "n", "p50 ms", "p99 ms", "max ms", "p50 x echo", "p99 x echo")


def yardstick_line(r: DispatchRun) -> str:
    return (
        f"yardstick: bare query round trip to an echo queryable: p50 {pct(r.echo_ms, 50):.2f} ms, "
        f"p99 {pct(r.echo_ms, 99):.2f} ms ({len(r.echo_ms)} queries, same run)"
    )


def summary_rows(r: DispatchRun) -> list[list[object]]:
    """A row per measure under SUMMARY_HEADERS, each against the echo yardstick."""
    echo50, echo99 = pct(r.echo_ms, 50), pct(r.echo_ms, 99)
    nan = float("nan")

    def row(name: str, ms: list[float]) -> list[object]:
        p50, p99 = pct(ms, 50), pct(ms, 99)
        return [
            name,
            len(ms),
            p50,
            p99,
            max(ms, default=nan),
            p50 / echo50 if echo50 else nan,
            p99 / echo99 if echo99 else nan,
        ]

    return [
        row("submit -> assigned", r.assigned_ms),
        row("  after the opening burst", r.steady_assigned_ms),
        row("submit -> completed", r.completed_ms),
        ["echo query (yardstick)", len(r.echo_ms), echo50, echo99, max(r.echo_ms, default=nan), 1.0, 1.0],
    ]


def summary_lines(r: DispatchRun, rate: float) -> list[str]:
    """What the table means: the run in words, the opening burst, the goal."""
    states = ", ".join(f"{k} {v}" for k, v in sorted(r.states.items()))
    a99 = pct(r.assigned_ms, 99)
    lines = [
        f"{r.tasks} tasks on {r.qubots} qubots at {rate:g} Hz, {r.concurrency} in flight: {states}; "
        f"{r.tasks_per_s:.2f} tasks/s completed over {r.seconds:.1f} s; mainframe {r.mainframe_cpu:.2f} cores; "
        f"fleet start {r.start_seconds:.1f} s; submits retried after a timeout: {r.submit_retries}",
        f"{r.auction} auctions: {len(r.assigned_ms)} assignments in {r.assign_span_s:.1f} s "
        f"({r.assignments_per_s:.1f} a second); the first {r.concurrency} tasks are submitted at once "
        + ("(priced together in few rounds)" if r.auction == "batch" else "(one auction each, in turn)"),
    ]
    goal = GOALS.get(r.qubots)
    if goal is not None:
        p99, rate_min = goal
        met = a99 < p99 and r.assignments_per_s >= rate_min
        lines.append(
            f"goal with {r.qubots} qubots: submit -> assigned p99 < {p99:g} ms"
            + (f" and >= {rate_min:g} assignments/s" if rate_min else "")
            + f": {a99:.0f} ms, {r.assignments_per_s:.0f}/s -> {'met' if met else 'MISSED'}"
        )
    return lines


def cost_comparison(
    world_name: str,
    n_qubots: int,
    n_tasks: int,
    concurrency: int | None,
    seed: int,
    rate: float,
    progress: Progress | None = None,
    seeds: int = 5,
) -> list[str]:
    """The total cost of the assignments under both auctions on this run's task stream
    (same seed, fleet and closed loop), replayed through the pure dispatcher; then the
    batch/single ratio over `seeds` streams (this seed and the next ones), since one
    stream's ratio is mostly where the two runs drifted apart."""
    from qubot_fleet.bench.dispatch_cost import cost_lines, replay_costs
    from qubot_fleet.world.grid import load_world

    world = load_world(world_name)
    conc = concurrency or n_qubots
    lines: list[str] = []
    ratios = []
    for k in range(max(seeds, 1)):
        goals = task_goals(world, n_tasks, seed + k)
        runs = [replay_costs(world, goals, n_qubots, conc, a, rate, progress) for a in ("batch", "single")]
        if k == 0:
            lines += cost_lines(runs)
        if runs[1].total > 0:
            ratios.append(runs[0].total / runs[1].total)
    if len(ratios) > 1:
        r = np.array(ratios)
        lines.append(
            f"batch / single total cost over {len(r)} seeded streams (seeds {seed}..{seed + len(r) - 1}): "
            f"mean {r.mean():.4f}, min {r.min():.4f}, max {r.max():.4f}; batch not worse in {int((r <= 1).sum())} "
            f"of {len(r)}"
        )
    return lines
