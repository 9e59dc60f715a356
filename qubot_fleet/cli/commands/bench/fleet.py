"""`qubot-fleet bench fleet`: how many qubot processes one machine holds, recorded without
loss (`bench.fleet`); the yardstick is a bare zenoh subscriber's receive rate, same run."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import add_qubot_mode, check_map, work_dir

COMMAND = ("bench", "fleet")
HELP = "N qubot processes at R Hz recorded by `record`: loss, latency, RSS, CPU vs a bare subscriber"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add_qubot_mode(parser)
    add("--qubots", type=int, nargs="+", default=[4], metavar="N", help="fleet sizes to run, e.g. 8 32 64 (default 4)")
    add("--rate", type=float, default=10.0, help="state rate per qubot, Hz (default 10)")
    add("--seconds", type=float, default=5.0, help="measured seconds per fleet (default 5)")
    add("--map", default="rooms_with_corridor", help="shipped world name")
    add("--yardstick-seconds", type=float, default=2.0, help="seconds of the bare-subscriber flood (default 2)")
    from qubot_fleet.ops.fleet_plan import FleetPlan
    from qubot_fleet.ops.launcher import STARTS

    nice = FleetPlan().qubot_nice
    add("--qubot-nice", type=int, default=nice, metavar="N", help=f"qubots run N nicer (0-19; default {nice})")
    add(
        "--start",
        nargs="+",
        choices=STARTS,
        default=["zygote"],
        help="how qubots start; several run side by side per fleet size (e.g. zygote spawn; default zygote)",
    )
    add("--per-qubot", action="store_true", help="print a row per qubot (always for N <= 8)")
    add("--run-dir", default=None, help="keep logs and recordings here (default: a temporary folder)")
    add("--plot", default=None, metavar="PNG", help="also draw latency and RSS per fleet size")
    add(
        "--ready-timeout",
        type=float,
        default=300.0,
        help="seconds for all qubots to print their ready line (default 300)",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from qubot_fleet.bench import fleet as bench
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.bench.recorder import bare_receive_rate
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs

    needs("matplotlib", "plot", "--plot", args.plot)
    if any(n < 1 for n in args.qubots) or args.rate <= 0 or args.seconds <= 0 or args.yardstick_seconds <= 0:
        raise CliError("--qubots, --rate, --seconds and --yardstick-seconds must be positive")
    if not 0 <= args.qubot_nice <= 19:
        raise CliError(f"--qubot-nice must be in [0, 19], got {args.qubot_nice}")
    if max(args.qubots) > 999:
        raise CliError("--qubots: at most 999 processes")
    check_map(args.map)
    ui.line(machine_line())
    with work_dir(args.run_dir, "bench-fleet-") as run_dir, ui.progress(None, "bench fleet") as bar:
        bar.update(text="yardstick: bare zenoh subscriber, flooded", force=True)
        bare, sent = bare_receive_rate(args.yardstick_seconds)
        ui.line(f"yardstick: bare zenoh subscriber receives {bare:,.0f} msg/s (publisher sent {sent:,.0f}/s)", err=True)
        runs = [
            bench.run_fleet(
                n,
                args.rate,
                args.seconds,
                run_dir,
                args.map,
                ready_timeout=args.ready_timeout,
                progress=bar,
                qubot_mode=args.qubot_mode,
                qubot_nice=args.qubot_nice,
                start=start,
            )
            for n in args.qubots
            for start in dict.fromkeys(args.start)
        ]
    ui.line(f"yardstick: bare zenoh subscriber process receives {bare:,.0f} msg/s on this machine (same run)")
    ui.table(bench.FLEET_HEADERS, bench.fleet_rows(runs, bare), markdown=True)
    for r in runs:
        if args.per_qubot or r.qubots <= 8:
            ui.line(f"\n{r.qubots} qubots ({r.start}), per qubot:")
            ui.table(bench.QUBOT_HEADERS, bench.qubot_rows(r), markdown=True)
    if args.plot:
        from qubot_fleet.bench.plots import plot_fleet

        ui.line(f"plot: {plot_fleet(runs, Path(args.plot))}")
    ui.line("\n" + bench.NOTE)
    for r in runs:
        ui.line(bench.goal_line(r))
        if r.live_error:
            ui.line(f"live view with {r.qubots} qubots not measured: {r.live_error}")
    return 0
