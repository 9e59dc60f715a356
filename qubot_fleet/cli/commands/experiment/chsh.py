"""`qubot-fleet experiment chsh`: a CHSH test over many Bell pairs from a real qnet
(`experiments.chsh`): S against 2 sqrt 2 (1 - p) and the classical bound 2."""

from __future__ import annotations

import argparse
import json

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "chsh")
HELP = "CHSH test over N distributed Bell pairs from qnet: S near 2 sqrt 2 (1 - p)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_force

    parser.add_argument("--pairs", type=int, default=4000, help="Bell pairs to measure (default 4000)")
    parser.add_argument(
        "--depolarize",
        type=float,
        nargs="+",
        default=[0.0],
        metavar="P",
        help="qnet's depolarizing probability per pair; several values: one qnet each (default 0)",
    )
    parser.add_argument("--seed", type=int, default=1, help="seed for qnet and both holders (default 1)")
    parser.add_argument(
        "--json", action="store_true", help="print the result as one JSON object (a list for several P)"
    )
    parser.add_argument(
        "--plot", default=None, metavar="PNG", help="plot S against P with 2 sqrt 2 (1 - p) and the classical bound"
    )
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, new_files
    from qubot_fleet.experiments.chsh import measure, plot, summary_line

    new_files(args.force, ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    from qubot_fleet.mesh.rpc import NoReply, RequestError

    if args.pairs < 8 or args.pairs > 1_000_000:
        raise CliError(f"--pairs must be in [8, 1000000], got {args.pairs}")
    if any(not 0.0 <= p <= 1.0 for p in args.depolarize):
        raise CliError(f"--depolarize values must be probabilities in [0, 1], got {args.depolarize}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    results = []
    try:
        for p in args.depolarize:
            with ui.progress(args.pairs, f"chsh: p={p:g}: pairs measured") as bar:
                results.append(measure(args.pairs, p, args.seed, progress=bar))
    except (RequestError, NoReply) as exc:
        raise CliError(f"qnet refused or did not answer: {exc}") from None
    except RuntimeError as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    if args.plot:
        plot(args.plot, results)
    if args.json:
        ui.line(json.dumps(results[0] if len(results) == 1 else results))
        return 0
    for r in results:
        ui.line(summary_line(r))
    return 0
