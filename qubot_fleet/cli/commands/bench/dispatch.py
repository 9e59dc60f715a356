"""`qubot-fleet bench dispatch`: submit-to-assigned and submit-to-completed latency, tasks/s.

A real fleet (router, mainframe with ledger and recording, N qubots) gets `navigate`
tasks to random free cells, at most --concurrency in flight (default one per qubot).
Yardstick (same run): a query round trip to a bare queryable process on the same router.
"""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import add_qubot_mode, check_map, work_dir

COMMAND = ("bench", "dispatch")
HELP = "navigate tasks through the real mainframe: submit->assigned and ->completed p50/p99, tasks/s"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add_qubot_mode(parser)
    add("--qubots", type=int, default=4, help="qubot processes (default 4)")
    add("--tasks", type=int, default=20, help="navigate tasks to run (default 20)")
    add("--concurrency", type=int, default=None, help="tasks in flight at once (default: one per qubot)")
    add("--rate", type=float, default=10.0, help="qubot tick rate, Hz (default 10)")
    add("--map", default="rooms_with_corridor", help="shipped world name")
    add("--seed", type=int, default=0, help="seed of the goal cells (default 0)")
    add("--task-timeout", type=float, default=60.0, help="seconds before a task counts as lost")
    add("--echo-queries", type=int, default=200, help="yardstick round trips (default 200)")
    add("--run-dir", default=None, help="keep logs, ledger and recording here (default: temporary)")
    add("--auction", choices=("batch", "single"), default="batch", help="the mainframe's auctions (default batch)")
    add("--cost-seeds", type=int, default=5, help="seeded streams the total cost is replayed on (default 5)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench import dispatch as bench
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui

    if args.qubots < 1 or args.tasks < 1 or args.rate <= 0 or args.echo_queries < 1:
        raise CliError("--qubots, --tasks, --rate and --echo-queries must be positive")
    if args.concurrency is not None and args.concurrency < 1:
        raise CliError("--concurrency must be positive")
    check_map(args.map)
    ui.line(machine_line())
    with work_dir(args.run_dir, "bench-dispatch-") as run_dir, ui.progress(None, "bench dispatch") as bar:
        r = bench.run_dispatch(
            args.qubots,
            args.tasks,
            run_dir,
            rate=args.rate,
            concurrency=args.concurrency,
            world_name=args.map,
            seed=args.seed,
            task_timeout=args.task_timeout,
            echo_queries=args.echo_queries,
            progress=bar,
            qubot_mode=args.qubot_mode,
            auction=args.auction,
        )
        costs = bench.cost_comparison(args.map, args.qubots, args.tasks, args.concurrency, args.seed, args.rate, bar)
    ui.line(bench.yardstick_line(r))
    ui.table(bench.SUMMARY_HEADERS, bench.summary_rows(r), markdown=True)
    for text in [*bench.summary_lines(r, args.rate), *costs]:
        ui.line(text)
    return 0
