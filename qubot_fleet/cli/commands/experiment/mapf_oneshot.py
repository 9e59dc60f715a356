"""`qubot-fleet experiment mapf-oneshot`: prioritized planning, PIBT and RHCR against
optimal CBS on seeded small instances (`experiments.mapf_oneshot`): success rates with
Wilson intervals, sum-of-costs ratios with bootstrap intervals."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace
from pathlib import Path

COMMAND = ("experiment", "mapf-oneshot")
HELP = "one-shot MAPF: prioritized, PIBT, RHCR vs optimal CBS (success rate, sum-of-costs ratio, intervals)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--agents", type=int, nargs="+", default=None, metavar="K", help="agent counts, 1..8 (default 2 4 6 8)")
    add("--sizes", type=int, nargs="+", default=None, metavar="N", help="map sides, 4..32 (default 8 12 16)")
    add("--instances", type=int, default=None, help="seeded instances per (size, agents) (default 20)")
    add("--seed", type=int, default=0, help="seed of every instance (default 0)")
    add("--obstacles", type=float, default=None, help="blocked share of each map, [0, 0.4] (default 0.2)")
    add("--cbs-nodes", type=int, default=None, help="CBS's node budget per instance (default 2000)")
    add(
        "--planners",
        nargs="+",
        default=None,
        metavar="NAME",
        help="prioritized and/or step planners run to completion (default: prioritized pibt rhcr)",
    )
    add("--preset", choices=["quick"], default=None, help="quick: 2 and 4 agents on 8x8, 4 instances each")
    add("--by-size", action="store_true", help="one row per map size too, not only pooled")
    add("--json", action="store_true", help="print the summaries and every trial as one JSON object")
    add("--plot", metavar="PNG", default=None, help="draw success and cost ratio against agents (needs matplotlib)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, output_folders, require
    from qubot_fleet.experiments import mapf_oneshot as study

    needs("matplotlib", "plot", "--plot", args.plot)
    output_folders(("--plot", args.plot))
    require((not args.plot or not Path(args.plot).exists(), f"--plot {args.plot} exists: not overwritten"))
    config = study.QUICK if args.preset == "quick" else study.OneShotConfig()
    given = {
        "agents": tuple(args.agents) if args.agents else None,
        "sizes": tuple(args.sizes) if args.sizes else None,
        "instances": args.instances,
        "obstacles": args.obstacles,
        "cbs_nodes": args.cbs_nodes,
        "planners": tuple(args.planners) if args.planners else None,
    }
    config = replace(config, seed=args.seed, **{k: v for k, v in given.items() if v is not None})
    known = study.known_planners()
    require(
        (all(p in known for p in config.planners), f"--planners must be among {', '.join(known)}"),
        (all(1 <= k <= 8 for k in config.agents), f"--agents must be in 1..8, got {list(config.agents)}"),
        (all(4 <= n <= 32 for n in config.sizes), f"--sizes must be in 4..32, got {list(config.sizes)}"),
        (config.instances >= 1, f"--instances must be >= 1, got {config.instances}"),
        (0.0 <= config.obstacles <= 0.4, f"--obstacles must be in [0, 0.4], got {config.obstacles:g}"),
        (config.cbs_nodes >= 1, f"--cbs-nodes must be >= 1, got {config.cbs_nodes}"),
        (args.seed >= 0, f"--seed must be >= 0, got {args.seed}"),
    )
    total = len(config.agents) * len(config.sizes) * config.instances
    with ui.progress(total, "mapf-oneshot: instances") as bar:
        trials = study.run_study(config, progress=bar)
    summaries = study.summarize(trials, seed=args.seed)
    if args.by_size:
        summaries += study.summarize(trials, by_size=True, seed=args.seed)
    if args.plot:
        study.plot(args.plot, summaries)
    if args.json:
        out = {"config": asdict(config), "summaries": [asdict(s) for s in summaries]}
        ui.line(json.dumps(out | {"trials": [asdict(t) for t in trials]}))
        return 0
    ui.table(study.HEADERS, study.table_rows(summaries), title=study.title(config), rule=True)
    if args.plot:
        ui.line(f"wrote {args.plot}")
    return 0
