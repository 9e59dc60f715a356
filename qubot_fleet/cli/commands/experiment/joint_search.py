"""`qubot-fleet experiment joint-search`: a group leader's joint moves, Durr-Hoyer against a scan, k = 2..7."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "joint-search")
HELP = "joint moves of k = 2..7 qubots: oracle queries vs N - 1, success under noise, the crossover k"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    a = parser.add_argument
    a("--preset", choices=("quick", "full"), default="full", help="quick: 20 groups per cell; full: 300")
    a("--instances", type=int, help="groups per (map, noise, k) (default: the preset's)")
    a("--k", type=int, nargs="+", metavar="K", help="group sizes, 2..7 (default 2 .. 7)")
    a("--maps", nargs="+", metavar="MAP", help="shipped maps, map files, open-RxC (default four_rooms open-12x12)")
    a("--noise", nargs="+", metavar="SPEC", help="noise models as `qubot --noise` (default none depolarizing=0.001)")
    a("--seed", type=int, default=0, help="seed of every instance and search (default 0)")
    a("--json", action="store_true", help="print the report as one JSON object")
    a("--plot", metavar="PNG", help="draw queries and success against k (needs the plot extra)")
    a("--force", action="store_true", help="overwrite the --plot file if it exists")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs
    from qubot_fleet.experiments import joint_search as ex
    from qubot_fleet.quantum.noise import parse_noise

    needs("matplotlib", "plot", "--plot", args.plot)
    if args.plot and Path(args.plot).exists() and not args.force:
        raise CliError(f"{args.plot} exists: not overwritten (--force to replace it)")
    ks, instances = ex.PRESETS[args.preset]
    ks = tuple(args.k) if args.k else ks
    instances = args.instances if args.instances is not None else instances
    if instances < 1 or any(not 2 <= k <= 7 for k in ks) or args.seed < 0:
        raise CliError("--instances must be >= 1, every --k in 2..7, --seed >= 0")
    noises = tuple(args.noise) if args.noise else ex.DEFAULT_NOISE
    try:
        for spec in noises:
            parse_noise(spec)
        maps = ex.resolve_maps(args.maps or ex.DEFAULT_MAPS)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    with ui.progress(None, "joint-search") as bar:
        report = ex.joint_search_experiment(maps, noises, sorted(set(ks)), instances, args.seed, bar)
    if args.plot:
        from qubot_fleet.experiments.joint_search_plot import plot_joint_search

        plot_joint_search(report, args.plot)
    if args.json:
        ui.line(json.dumps({**asdict(report), "slopes": ex.sqrt_fit(report)}))
        return 0
    ui.table(*ex.report_table(report), title=f"joint-move decisions ({instances} groups per row)", rule=True)
    for text in ex.crossover_lines(report):
        ui.line(text)
    slopes = ", ".join(f"{key} {v:.3f}" for key, v in ex.sqrt_fit(report).items())
    ui.line(f"log-log slope of queries against 5^k (sqrt N: 0.5): {slopes}")
    if args.plot:
        ui.line(f"wrote {args.plot}")
    ui.line(f"{report.seconds:.1f} s")
    return 0
