"""`qubot-fleet demo`: a fleet end to end, on embedded defaults, in under a minute (`ops.demo`).

Launches 4 qubots on the rooms world, hands out a scripted mix of tasks through the
mainframe, waits for them, prints a summary and how to replay the recording.
"""

from __future__ import annotations

import argparse
import time

from qubot_fleet.cli import CliError

COMMAND = ("demo",)
HELP = "launch 4 qubots, run a scripted mix of tasks, print a summary and the replay command"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.ops.local_fleet import add_fleet_arguments

    add_fleet_arguments(parser, qubots=4)
    # One planted dipole, under the east corridor (cell 2,12) for site seed 5: the patrol finds it.
    parser.set_defaults(port=0, anomalies=1, site_seed=5)
    parser.add_argument("--timeout", type=float, default=50.0, help="seconds to wait for the tasks (default 50)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.layout_file import write_fleet_layout
    from qubot_fleet.nodes.lifecycle import StopFlag
    from qubot_fleet.ops.demo import SUMMARY_HEADERS, run_demo, summary_row
    from qubot_fleet.ops.local_fleet import PlanError, plan_from_args

    if args.run_dir is None:
        args.run_dir = f"runs/demo-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        plan, specs, run_dir = plan_from_args(args)
    except PlanError as exc:
        raise CliError(str(exc)) from None
    plan.layout = write_fleet_layout(plan, specs, run_dir)
    stop = StopFlag()
    t0 = time.monotonic()
    try:
        with ui.progress(None, "demo: tasks finished") as bar:
            records = run_demo(plan, specs, run_dir, args.timeout, stop.is_set, ui.line, on_progress=bar)
    except RuntimeError as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    ui.table(SUMMARY_HEADERS, [summary_row(r) for r in records])
    completed = sum(r.state == "completed" for r in records)
    ui.line(f"\n{completed}/{len(records)} tasks completed in {time.monotonic() - t0:.1f} s")
    ui.line(f"recording: {plan.record}\nreplay:    qubot-fleet replay info {plan.record}")
    return 0 if completed == len(records) else 1
