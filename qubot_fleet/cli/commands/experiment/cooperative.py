"""`qubot-fleet experiment cooperative`: do qubots that share their tables learn faster?

N learner processes share value tables and amplitudes until the shared greedy policy is
optimal (`experiments.cooperative`); with `--worker` this is one of those processes.
"""

from __future__ import annotations

import argparse
import json

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "cooperative")
HELP = "cooperative learning: N learner processes share value tables/amplitudes; episodes until the shared policy is optimal"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.learning.base import ALGORITHMS
    from qubot_fleet.mesh.session import add_mesh_arguments

    parser.add_argument("--qubots", type=int, nargs="+", default=[1, 2, 4], help="fleet sizes (default 1 2 4)")
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[1], help="seeds, one run per seed and size (default 1)"
    )
    parser.add_argument(
        "--map", default="rooms_with_corridor", metavar="NAME|FILE", help="world (default rooms_with_corridor)"
    )
    parser.add_argument(
        "--algorithm",
        default="q-learning",
        choices=ALGORITHMS,
        help="learning rule (default q-learning; qrl shares V and the amplitudes)",
    )
    parser.add_argument("--alpha", type=float, default=0.1, help="learning rate (default 0.1)")
    parser.add_argument("--sync-every", type=int, default=5, help="episodes between table exchanges (default 5)")
    parser.add_argument("--max-episodes", type=int, default=500, help="episodes per qubot at most (default 500)")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument("--plot", default=None, metavar="PNG", help="also plot episodes per qubot against fleet size")
    parser.add_argument("--worker", default=None, metavar="CONFIG", help=argparse.SUPPRESS)  # one learner (JSON)
    add_mesh_arguments(parser)


def _worker(args: argparse.Namespace) -> int:
    import json

    from qubot_fleet.mesh.session import options_from_args
    from qubot_fleet.nodes.coop_worker import WorkerConfig, run_worker
    from qubot_fleet.nodes.lifecycle import StopFlag

    return run_worker(WorkerConfig(**json.loads(args.worker)), options_from_args(args), StopFlag())


def run(args: argparse.Namespace) -> int:
    if args.worker:
        return _worker(args)
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, require, world
    from qubot_fleet.experiments import cooperative as coop

    needs("matplotlib", "plot", "--plot", args.plot)

    require(
        (all(1 <= n <= 16 for n in args.qubots), f"--qubots sizes must be in [1, 16], got {args.qubots}"),
        (all(s >= 0 for s in args.seeds), f"--seeds must be >= 0, got {args.seeds}"),
        (0 < args.alpha <= 1, f"--alpha must be in (0, 1], got {args.alpha}"),
        (1 <= args.sync_every <= args.max_episodes, "--sync-every must be >= 1 and --max-episodes >= --sync-every"),
    )
    world(args.map)
    setup = coop.Setup(args.map, args.algorithm, args.alpha, args.sync_every, args.max_episodes)
    try:
        with ui.progress(None, "cooperative") as bar:
            results = coop.run_study(args.qubots, args.seeds, setup, progress=bar)
    except RuntimeError as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    summary = coop.summarize(args.qubots, results)
    if args.plot:
        coop.plot(args.plot, summary)
    if args.json:
        out = {"algorithm": args.algorithm, "map": args.map, "sync_every": args.sync_every, "runs": results}
        ui.line(json.dumps({**out, "summary": summary}))
        return 0
    ui.table(
        [*(ui.right(h) for h in coop.SUMMARY_HEADERS[:-1]), coop.SUMMARY_HEADERS[-1]],
        coop.summary_rows(summary),
        title=f"cooperative learning, {args.algorithm} on {args.map}, tables shared every {args.sync_every} episodes",
    )
    return 0 if all(s["all_optimal"] for s in summary) else 1
