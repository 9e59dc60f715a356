"""`qubot-fleet bench mesh`: a multi-host fleet on zenoh routers in network namespaces (root).

Each host is a namespace with its own router, the routers linked to each other, the
qubots clients of their host's router, the mainframe on host 0 (`bench.mesh`).
Cross-host dispatch latency, recorded loss, router CPU, a partition of the last host;
on links shaped in user space (`--delay-ms`, `bench.faultlab.shaper`), and with `--shaped-also`
a clean run first, the two side by side.
"""

from __future__ import annotations

import argparse

from qubot_fleet.bench.faultlab.shaping import Shaping
from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import check_map, work_dir

COMMAND = ("bench", "mesh")
HELP = "N hosts (namespaces) x M qubots on linked routers: cross-host dispatch, loss, router CPU, partition"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--hosts", type=int, default=4, help="hosts, each a network namespace with its own router (default 4)")
    add("--qubots-per-host", type=int, default=32, help="qubot processes per host (default 32)")
    add("--tasks", type=int, default=None, help="navigate tasks in the closed loop (default: 2 per qubot)")
    add("--concurrency", type=int, default=None, help="tasks in flight at once (default: one per qubot)")
    add("--rate", type=float, default=10.0, help="qubot tick rate, Hz (default 10)")
    add("--netem", default=None, metavar="SPEC", help='tc netem on every link, e.g. "delay 20ms loss 1%%"')
    Shaping.add_arguments(parser, delay_default=None)  # none: clean links
    add("--shaped-also", action="store_true", help="a clean run first, then the shaped one; side by side")
    add("--no-partition", action="store_true", help="skip cutting off the last host")
    add("--map", default="rooms_with_corridor", help="shipped world name")
    add("--seed", type=int, default=0, help="seed of the goal cells (default 0)")
    add("--run-dir", default=None, help="keep logs, ledger and recording here (default: temporary)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench import mesh as bench
    from qubot_fleet.bench import mesh_report as report
    from qubot_fleet.bench.faultlab.netns import NetnsError, unavailable
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui

    if min(args.hosts, args.qubots_per_host, args.concurrency or 1) < 1 or args.rate <= 0:
        raise CliError("--hosts, --qubots-per-host, --concurrency and --rate must be positive")
    shaped = args.delay_ms is not None or args.loss_model > 0
    if shaped and args.netem:
        raise CliError("--netem and the user-space shaper (--delay-ms, --loss-model): one or the other")
    if args.shaped_also and not shaped:
        raise CliError("--shaped-also needs --delay-ms (or --loss-model)")
    try:
        shaping = Shaping.from_args(args) if shaped else None
    except ValueError as exc:
        raise CliError(f"bench mesh: {exc}") from None
    why = unavailable()
    if why:
        raise CliError(f"bench mesh: {why}")
    check_map(args.map)
    tasks = args.tasks or 2 * args.hosts * args.qubots_per_host
    ui.line(machine_line())
    with work_dir(args.run_dir, "bench-mesh-") as run_dir, ui.progress(None, "bench mesh") as bar:
        try:
            runs = bench.run_mesh_series(
                args.hosts,
                args.qubots_per_host,
                tasks,
                run_dir,
                shaping=shaping,
                clean_too=args.shaped_also,
                progress=bar,
                rate=args.rate,
                netem=args.netem,
                partition=not args.no_partition,
                seed=args.seed,
                world_name=args.map,
                concurrency=args.concurrency,
            )
        except NetnsError as exc:
            raise CliError(f"bench mesh: {exc}") from None
    ui.table(*report.side_by_side(runs), markdown=True)
    for r in runs:
        for text in report.lines(r):
            ui.line(text)
    return 0
