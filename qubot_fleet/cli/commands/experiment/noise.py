"""`qubot-fleet experiment noise`: routes and decisions against noise strength, and Table 1 under noise."""

from __future__ import annotations

import argparse
import time

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "noise")
HELP = "route length, success and wrong decisions against noise (planning, learned policy); noisy Table 1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_force

    parser.add_argument("--map", default="rooms_with_corridor", help="shipped world name or map file")
    add = parser.add_argument
    add("--preset", choices=("full", "quick"), default="full", help="full (about 6 min) or quick (under 30 s)")
    add("--seeds", type=int, default=None, help="seeds 0..N-1 per arm and level (full: 20, quick: 3)")
    add("--levels", type=float, nargs="+", default=None, metavar="EPS", help="noise strengths (default: the preset's)")
    add("--arms", nargs="+", default=None, metavar="ARM", help="plan plan-lean policy (full: all)")
    add("--table-eps", type=float, nargs="+", default=None, metavar="EPS", help="Table 1 depolarizing per iteration")
    add("--trials", type=int, default=None, help="trajectories per sampled Table 1 cell (full: 200, quick: 50)")
    add("--wide", action="store_true", help="print every column of Table 1 (default: the 80-column table)")
    parser.add_argument("--csv", metavar="PREFIX", help="write PREFIX_routes.csv and PREFIX_table.csv")
    parser.add_argument("--plot", metavar="PNG", help="draw the figure (needs the plot extra)")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, new_files
    from qubot_fleet.experiments import noise as ex
    from qubot_fleet.world.grid import load_world

    preset = ex.PRESETS[args.preset]
    seeds = preset.seeds if args.seeds is None else args.seeds
    trials = preset.trials if args.trials is None else args.trials
    if seeds < 1 or trials < 0:
        raise CliError("--seeds must be >= 1 and --trials >= 0")
    csvs = [f"{args.csv}_routes.csv", f"{args.csv}_table.csv"] if args.csv else []
    new_files(args.force, *(("--csv", p) for p in csvs), ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    try:
        world = load_world(args.map)
    except (OSError, ValueError) as exc:
        raise CliError(f"cannot load map {args.map!r}: {exc}") from None
    t0 = time.monotonic()
    with ui.progress(None, "experiment noise") as bar:
        try:
            report = ex.noise_experiment(
                world,
                args.levels or preset.levels,
                range(seeds),
                args.arms or preset.arms,
                args.table_eps or preset.table_eps,
                trials,
                bar,
            )
        except ValueError as exc:
            raise CliError(str(exc)) from None
    for title, head, body in ex.report_tables(report, world, args.wide):
        ui.table(head, body, title=title, rule=True)
        ui.line()
    tables: tuple[list[ex.RouteSummary] | list[ex.NoisyRow], ...] = (list(report.routes), list(report.table))
    for path, rows in zip(csvs, tables):
        ex.write_csv(path, rows, args.force)
        ui.line(f"wrote {path}")
    if args.plot:
        from qubot_fleet.experiments.noise_plot import plot_noise

        plot_noise(report.routes, report.table, args.plot)
        ui.line(f"wrote {args.plot}")
    ui.line(f"{time.monotonic() - t0:.0f} s")
    return 0
