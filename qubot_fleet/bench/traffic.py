"""`bench traffic`: lifelong MAPF on one seeded task stream, one row per planner.

The reference planners (traffic.planners: independent agents, windowed prioritized
planning, PIBT) run in this process on the stream's ticks, each timed with the
wall clock this shell hands to the pure simulation. The fleet itself (qubot processes
on the mesh under the mainframe's traffic schedule) is run by ``run_fleet``: the seam
that takes the same stream and answers the same row, so the fleet's figures sit in the
same table as the yardsticks they are measured against.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from qubot_fleet.bench.traffic_fleet import FleetTrafficRun, run_fleet_traffic
from qubot_fleet.experiments.planners import ALL_PLANNERS as STEP_PLANNERS
from qubot_fleet.progress import Progress
from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.lifelong import TICK_S, TaskStream, TrafficMetrics, measure
from qubot_fleet.world.grid import World

__all__ = ["HEADERS", "as_json", "make_stream", "row", "run_fleet", "run_reference", "ticks_for"]

HEADERS = [
    "planner",
    "goals",
    "throughput /agent/min",
    "wait share",
    "wait /goal s",
    "makespan s",
    "vertex",
    "swap",
    "following",
    "plan ms mean",
    "plan ms p99",
]


def ticks_for(seconds: float) -> int:
    return max(1, int(round(seconds / TICK_S)))


def make_stream(world: World, qubots: int, seed: int, stopped: int = 0) -> TaskStream:
    """The run's stream; the first ``stopped`` agents are dead from the start (they hold
    their cells and get no tasks)."""
    if not 0 <= stopped < qubots:
        raise ValueError(f"stopped agents must be in 0..{qubots - 1}, got {stopped}")
    return TaskStream(Floor(world), qubots, seed, frozenset(range(stopped)))


def run_reference(
    stream: TaskStream,
    planners: Sequence[str],
    seconds: float,
    progress: Progress | None = None,
) -> list[TrafficMetrics]:
    """Each named reference planner on the stream: a lifelong run of ``seconds`` of ticks
    and a batch run (limit: as many ticks)."""
    ticks = ticks_for(seconds)
    out = []
    for name in planners:
        if progress is not None:
            progress(text=f"{name}: {ticks} ticks of {stream.agents} agents")
        out.append(measure(stream.floor, name, STEP_PLANNERS[name], stream, ticks, time.perf_counter, ticks))
    return out


def run_fleet(
    stream: TaskStream,
    seconds: float,
    run_dir: Path,
    *,
    kill_at: float | None = None,
    progress: Progress | None = None,
) -> tuple[TrafficMetrics, FleetTrafficRun]:
    """The real fleet on the same stream: qubot processes on the mesh, the mainframe's
    traffic schedule granting cells, conflicts read from the recording (bench.traffic_fleet).
    Planning time is the schedule's own service time per ask (the qubots decide on their
    MQCUs in their own processes); waits are what the qubots' results report."""
    world = stream.floor.world
    run = run_fleet_traffic(
        world.name,
        stream.agents,
        seconds,
        stream.seed,
        run_dir,
        starts=stream.starts(),
        next_goal=stream.next_goal,
        stopped=stream.stopped,
        batch_goals=stream.batch_goals(),
        batch_limit_s=seconds,
        kill_at=kill_at,
        progress=progress,
    )
    moving = stream.agents - len(stream.stopped) - (1 if run.killed else 0)
    goals = run.completed
    waited = sum(run.waited_s)
    ticks = ticks_for(seconds)
    metrics = TrafficMetrics(
        planner="fleet (processes)",
        agents=stream.agents,
        ticks=ticks,
        goals_reached=goals,
        throughput=run.throughput(moving),
        wait_share=waited / (moving * seconds) if moving else 0.0,
        wait_per_goal_s=waited / goals if goals else None,
        makespan_ticks=None if run.makespan_s is None else ticks_for(run.makespan_s),
        batch_limit=ticks,
        vertex=run.vertex_conflicts,
        swap=run.swaps,
        following=run.following,
        plan_ms_mean=run.schedule.get("ask_us_p50", 0) / 1000.0,
        plan_ms_p99=run.schedule.get("ask_us_p99", 0) / 1000.0,
    )
    return metrics, run


def _s(ticks: int | None) -> str:
    return "-" if ticks is None else f"{ticks * TICK_S:.1f}"


def row(m: TrafficMetrics) -> list[Any]:
    return [
        m.planner,
        m.goals_reached,
        f"{m.throughput:.2f}",
        f"{m.wait_share:.3f}",
        "-" if m.wait_per_goal_s is None else f"{m.wait_per_goal_s:.2f}",
        _s(m.makespan_ticks) if m.makespan_ticks is not None else f">{_s(m.batch_limit)}",
        m.vertex,
        m.swap,
        m.following,
        f"{m.plan_ms_mean:.2f}",
        f"{m.plan_ms_p99:.2f}",
    ]


def as_json(world: World, stream: TaskStream, seconds: float, metrics: Sequence[TrafficMetrics]) -> dict[str, Any]:
    return {
        "map": world.name,
        "qubots": stream.agents,
        "stopped": sorted(stream.stopped),
        "seconds": seconds,
        "tick_s": TICK_S,
        "seed": stream.seed,
        "loadavg": list(os.getloadavg()),
        "rows": [asdict(m) for m in metrics],
    }
