"""`qubot-fleet experiment grover-navigate`: where Grover pays, with waypoints as actions."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "grover-navigate")
HELP = "macro-action navigation: Durr-Hoyer queries vs classical comparisons per decision and per route"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_force

    add = parser.add_argument
    add("--preset", choices=("full", "quick"), default="full", help="full (about a minute of CPU) or quick (<30 s)")
    add("--size", type=int, default=None, help="side of the decision sweep's map (full: 512, quick: 160)")
    add("--obstacles", type=float, default=0.2, help="blocked share of every map (default 0.2)")
    add("--radii", type=int, nargs="+", default=None, help="decision sweep radii (full: 2 .. 226, quick: 2 .. 57)")
    add("--decisions", type=int, default=None, help="decisions per radius (full: 100, quick: 20)")
    add("--route-size", type=int, default=None, help="side of the route maps (full: 256, quick: 96)")
    add("--route-radii", type=int, nargs="+", default=None, help="route radii (full: 1 2 .. 64, quick: 1 4 16 32)")
    add("--seeds", type=int, default=None, help="route maps, one per seed (full: 10, quick: 2; 0 skips)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the decision sweep (default 0)")
    parser.add_argument("--method", choices=("auto", "dense", "subspace"), default="auto", help="simulator path")
    parser.add_argument("--plot", metavar="PNG", help="draw both sweeps (needs matplotlib)")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, new_files
    from qubot_fleet.experiments import grover_navigate as gn
    from qubot_fleet.world.largemaps import generate_map

    preset = gn.PRESETS[args.preset]
    for name in ("size", "decisions", "route_size", "seeds"):
        if getattr(args, name) is None:
            setattr(args, name, getattr(preset, name))
    radii = args.radii or list(preset.radii)
    route_radii = args.route_radii or list(preset.route_radii)
    if min(radii + route_radii) < 1 or args.decisions < 1 or args.seeds < 0 or min(args.size, args.route_size) < 8:
        raise CliError("radii and --decisions must be >= 1, --seeds >= 0, map sides >= 8")
    if not 0 <= args.obstacles < 0.6:
        raise CliError(f"--obstacles must be in [0, 0.6), got {args.obstacles}")
    new_files(args.force, ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    with ui.progress(None, "grover-navigate") as bar:
        bar(text=f"generating a {args.size} x {args.size} map")
        world = generate_map(args.size, args.size, obstacles=args.obstacles, seed=args.seed)
        rows = gn.decision_sweep(
            world,
            radii,
            np.random.default_rng(args.seed),
            decisions=args.decisions,
            method=args.method,
            progress=bar,
        )
        routes = (
            gn.route_sweep(
                route_radii,
                args.seeds,
                size=args.route_size,
                obstacles=args.obstacles,
                method=args.method,
                progress=bar,
            )
            if args.seeds
            else []
        )
    cross = gn.measured_crossover(rows)
    title = f"{world.name} ({args.decisions} random free cells, seed {args.seed})"
    ui.table(*gn.decision_table(rows), title=f"decisions on {title}", rule=True)
    ui.line(gn.crossover_line(cross))
    if routes:
        ui.table(*gn.route_table(routes), title=gn.route_title(routes), rule=True)
    if args.plot:
        gn.plot_grover_navigate(rows, cross, routes, args.plot)
        ui.line(f"wrote {args.plot}")
    return 0
