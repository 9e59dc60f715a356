"""`qubot-fleet experiment patrol`: P_d against dipole moment and depth at a fixed false-alarm
rate, SquidSensor against QuantumWellHallSensor, through the survey's own background fit."""

from __future__ import annotations

import argparse
import os
import time

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "patrol")
HELP = "patrol (Sec. 4): smallest dipole moment detected at P_d=0.9, nominal P_fa=1e-3 (measured), SQUID vs Hall, ROC"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_force

    parser.add_argument(
        "--preset", default="quick", choices=["quick", "full"], help="quick (<1 min) or full (default quick)"
    )
    parser.add_argument("--sites", type=int, default=None, help="planted sites per point (default: the preset's)")
    parser.add_argument("--clean-sites", type=int, default=None, help="clean sites per sensor (default: the preset's)")
    parser.add_argument("--seed", type=int, default=None, help="seed of every draw (default 0)")
    parser.add_argument("--csv", metavar="FILE", help="write every point as CSV (a new file)")
    parser.add_argument("--plot", metavar="PNG", help="draw P_d, ROC and m_90 (a new file; needs matplotlib)")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, new_files
    from qubot_fleet.experiments.patrol import run_patrol, with_overrides
    from qubot_fleet.experiments.patrol_report import header, plot_patrol, tables, verdict, write_csv

    for flag, value in (("--sites", args.sites), ("--clean-sites", args.clean_sites)):
        if value is not None and value < 1:
            raise CliError(f"{flag} must be >= 1, got {value}")
    new_files(args.force, ("--csv", args.csv), ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    cfg = with_overrides(args.preset, sites=args.sites, clean_sites=args.clean_sites, seed=args.seed)
    load, started = os.getloadavg()[0], time.monotonic()
    with ui.progress(None, "experiment patrol") as bar:
        result = run_patrol(cfg, progress=bar)
    ui.line(header(result))
    for title, columns, rows in tables(result):
        ui.table(columns, rows, title=title)
    ui.line(verdict(result))
    ui.line(f"({time.monotonic() - started:.1f} s, load average {load:.1f} at start)")
    try:
        if args.csv:
            with open(args.csv, "w" if args.force else "x", newline="", encoding="utf-8") as fh:
                write_csv(result, fh)
            ui.line(f"csv: {args.csv}")
        if args.plot:
            plot_patrol(result, args.plot)
            ui.line(f"plot: {args.plot}")
    except OSError as exc:
        raise CliError(f"cannot write output: {exc}") from None
    return 0
