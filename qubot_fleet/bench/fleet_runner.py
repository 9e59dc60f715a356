"""The benches' one fleet set-up: a plan on a free port with its files in the run folder, and
the order a bench starts it in (what the qubots need first, then the qubots, timed).

Why one: every fleet bench (fleet, dispatch, soak, chaos, traffic, mesh) runs the qubots
exactly as `launch` does, through `FleetPlan` and `Fleet`; the choices they share (no
qnet, a tag that keeps a kept run folder's files apart, how the qubots start, what
starts before them) are made here once.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes
from qubot_fleet.ops.launcher import Fleet, Start
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.supervisor import free_port
from qubot_fleet.world.grid import World

Say = Callable[[str], None]
# for benches that kill qubots on purpose: each comes back within seconds, however often
RESTART_AT_ONCE: dict[str, Any] = {"restart": "on-failure", "max_restarts": 10_000, "backoff": 0.5, "backoff_cap": 2.0}


def run_tag() -> str:
    """Apart from every other run: a kept run folder never mixes two runs' files."""
    return f"{os.getpid()}-{time.time_ns() // 1_000_000}"


def bench_plan(
    kind: str,
    n: int,
    run_dir: Path,
    world: str = "rooms_with_corridor",
    qubot_mode: str | None = None,
    tag: str | None = None,
    **fields: Any,
) -> FleetPlan:
    """A fleet named `<kind><n>` on a free loopback port, without qnet, its ledger and
    recording `<run_dir>/<kind>-<tag>.db|.mcap`; `fields` set any other plan field
    (`db=None` for a fleet without a mainframe's ledger). `qubot_mode`: peer or client,
    None for what `launch` uses; `tag` a `run_tag()` the caller uses too."""
    tag = tag or run_tag()
    values: dict[str, Any] = {
        "fleet": f"{kind}{n}",
        "qubots": n,
        "world": world,
        "endpoint": f"tcp/127.0.0.1:{free_port()}",
        "db": run_dir / f"{kind}-{tag}.db",
        "record": run_dir / f"{kind}-{tag}.mcap",
        "qnet": False,
        **fields,
    }
    plan = FleetPlan(**values)
    if qubot_mode:
        plan.qubot_mode = qubot_mode
    return plan


def qubot_specs(specs: Iterable[ProcessSpec]) -> list[str]:
    """The qubots of a process list (what a zygote may fork)."""
    return [s.name for s in specs if s.fork]


def bench_fleet(
    plan: FleetPlan,
    world: World,
    log_dir: Path,
    start: Start | None = None,
    extra: Iterable[ProcessSpec] = (),
    keep: Callable[[ProcessSpec], bool] = lambda _s: True,
    **fleet_args: Any,
) -> Fleet:
    """The plan's processes (those `keep` keeps, then `extra`) as a Fleet with a 20 s stop
    grace (a mainframe finishing a long recording); `start` defaults to the plan's."""
    specs = [*(s for s in plan_processes(plan, world) if keep(s)), *extra]
    fleet_args.setdefault("restart", "never")
    fleet_args.setdefault("grace", 20.0)
    return Fleet(specs, log_dir, start=start or plan.start, **fleet_args)


def start_fleet(
    fl: Fleet,
    ready_timeout: float = 300.0,
    say: Say | None = None,
    before: Iterable[str] = ("mainframe",),
    wave: int | None = None,
) -> float:
    """The router and zygote, then `before` (what the qubots need running), each waited
    for; then the qubots, all at once or `wave` at a time. Seconds from the first qubot's
    start to the last one ready."""
    say = say or (lambda _t: None)
    names = {c.name for c in fl.children}
    fl.start_all_then_wait(fl.first(), ready_timeout)
    fl.start([b for b in before if b in names], ready_timeout=ready_timeout)
    qubots = qubot_specs(c.spec for c in fl.children)
    t0 = time.monotonic()
    say(f"{len(qubots)} qubots: starting")
    step = wave or max(1, len(qubots))
    deadline = t0 + ready_timeout
    for i in range(0, len(qubots), step):
        started = [fl.child(q).start() for q in qubots[i : i + step]]
        for child in started:
            child.wait_ready(max(1.0, deadline - time.monotonic()))
        if wave:
            say(f"{len(qubots)} qubots: {min(i + step, len(qubots))} ready")
    return time.monotonic() - t0
