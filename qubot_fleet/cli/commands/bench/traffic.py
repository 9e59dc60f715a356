"""`qubot-fleet bench traffic`: lifelong MAPF on one seeded task stream (`bench.traffic`):
throughput, waits, makespan, conflicts and planning time of each reference planner."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from qubot_fleet.cli import CliError

COMMAND = ("bench", "traffic")
HELP = (
    "lifelong MAPF: throughput, waits, makespan, conflicts of independent, RHCR (with and without following) and PIBT"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.experiments.planners import ALL_PLANNER_HELP as PLANNER_HELP

    add = parser.add_argument
    add("--map", default="random-32-32-10", help="shipped world or map file (default random-32-32-10)")
    add("--qubots", type=int, default=16, help="agents on the floor, 1 to half its free cells (default 16)")
    add("--seconds", type=float, default=60.0, help="simulated seconds of the lifelong run, 10 ticks each (default 60)")
    add("--seed", type=int, default=0, help="seed of the task stream (default 0)")
    add("--stopped", type=int, default=0, help="agents dead from the start, holding their cells (default 0)")
    add(
        "--planners",
        nargs="+",
        default=[p for p in PLANNER_HELP if p != "fleet-rules"],
        metavar="NAME",
        help="; ".join(f"{k}: {v}" for k, v in PLANNER_HELP.items())
        + " (default: all but fleet-rules, which is slow in one process; --fleet runs the real fleet)",
    )
    add("--fleet", action="store_true", help="also the real fleet: qubot processes under the traffic schedule")
    add("--kill-at", type=float, metavar="S", help="with --fleet: SIGKILL one qubot S seconds in")
    add("--run-dir", default="runs/bench-traffic", help="with --fleet: logs, ledger, recording (default %(default)s)")
    add("--json", action="store_true", help="print the rows as one JSON object")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench import traffic as bench
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import require, world
    from qubot_fleet.experiments.planners import ALL_PLANNERS as STEP_PLANNERS

    unknown = [p for p in args.planners if p not in STEP_PLANNERS]
    require(
        (not unknown, f"--planners: unknown {', '.join(unknown)}; known: {', '.join(STEP_PLANNERS)}"),
        (args.qubots >= 1, f"--qubots must be >= 1, got {args.qubots}"),
        (0 < args.seconds <= 3600, f"--seconds must be in (0, 3600], got {args.seconds:g}"),
        (args.seed >= 0, f"--seed must be >= 0, got {args.seed}"),
    )
    floor_map = world(args.map)
    try:
        stream = bench.make_stream(floor_map, args.qubots, args.seed, args.stopped)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    with ui.progress(len(args.planners) + args.fleet, "bench traffic") as bar:
        metrics = bench.run_reference(stream, args.planners, args.seconds, progress=bar)
        bar.update(len(args.planners))
        if args.fleet:
            row, run = bench.run_fleet(stream, args.seconds, Path(args.run_dir), kill_at=args.kill_at, progress=bar)
            metrics.append(row)
            bar.show(f"fleet: recording {run.recording}, {run.unfinished} tasks unfinished, killed {run.killed}")
    if args.json:
        ui.line(json.dumps(bench.as_json(floor_map, stream, args.seconds, metrics)))
        return 0
    ui.line(machine_line())
    title = (
        f"bench traffic: {floor_map.name} ({floor_map.rows}x{floor_map.cols}), {args.qubots} agents"
        f" ({args.stopped} stopped), {args.seconds:g} s lifelong + a batch of one goal each, seed {args.seed}"
    )
    ui.table(
        [ui.right(h) if i else h for i, h in enumerate(bench.HEADERS)], [bench.row(m) for m in metrics], title=title
    )
    return 0
