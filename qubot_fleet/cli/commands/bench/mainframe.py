"""`qubot-fleet bench mainframe`: one real mainframe under load generators standing in for
N qubots (`bench.mainframe`): states recorded and lost, CPU per 1,000 states/s, submit ->
assigned p50/p99 under a steady task stream, and the first size where it breaks.
Yardsticks (same run): a bare subscriber's states/s and the echo query round trip."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import check_map, work_dir

COMMAND = ("bench", "mainframe")
HELP = "one mainframe under stand-in qubots (load generators): loss, CPU per 1k states/s, assign p99, where it breaks"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--qubots", type=int, nargs="+", default=[256], metavar="N", help="fleet sizes, e.g. 256 1000 2000")
    add("--seconds", type=float, default=10.0, help="measured seconds per size (default 10)")
    add("--task-rate", type=float, default=5.0, help="navigate tasks submitted per second, Poisson (default 5)")
    add("--generators", type=int, default=4, help="load generator processes (default 4)")
    add("--map", default="rooms_with_corridor", help="shipped world name")
    add("--seed", type=int, default=0, help="seed of the task stream and the stand-ins' task times (default 0)")
    add("--run-dir", default=None, help="keep logs, ledgers and recordings here (default: temporary)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench import mainframe as bench
    from qubot_fleet.bench import mainframe_report as report
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui

    if any(n < 1 for n in args.qubots) or args.seconds <= 0 or args.generators < 1 or args.task_rate < 0:
        raise CliError("--qubots, --seconds and --generators must be positive, --task-rate not negative")
    if max(args.qubots) > 9999:
        raise CliError("--qubots: at most 9999 stand-ins (their ids have four digits)")
    check_map(args.map)
    ui.line(machine_line())
    with work_dir(args.run_dir, "bench-mainframe-") as run_dir, ui.progress(None, "bench mainframe") as bar:
        runs = bench.run_mainframe_bench(
            args.qubots,
            args.seconds,
            args.task_rate,
            args.generators,
            run_dir,
            args.map,
            args.seed,
            progress=bar,
        )
    ui.table(report.HEADERS, report.rows(runs), markdown=True)
    for text in report.lines(runs, args.task_rate):
        ui.line(text)
    ui.line(machine_line())
    return 0
