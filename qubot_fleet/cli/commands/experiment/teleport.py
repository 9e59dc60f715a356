"""`qubot-fleet experiment teleport`: teleport random states between two real qubot
processes over qnet's Bell pairs (`experiments.teleport`); fidelity against 1 - p/2."""

from __future__ import annotations

import argparse
import json

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "teleport")
HELP = "teleport random qubit states between two qubot processes; fidelity vs 1 - p/2"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--states", type=int, default=10, help="random states to teleport (default 10)")
    parser.add_argument("--depolarize", type=float, default=0.0, metavar="P", help="qnet's depolarizing probability")
    parser.add_argument("--seed", type=int, default=1, help="seed of the states and of qnet (default 1)")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.experiments.teleport import run_teleport, summary_line

    if not 1 <= args.states <= 1000:
        raise CliError(f"--states must be in [1, 1000], got {args.states}")
    if not 0.0 <= args.depolarize <= 1.0:
        raise CliError("--depolarize must be a probability in [0, 1]")
    try:
        with ui.progress(args.states, "teleport: states") as bar:
            out = run_teleport(args.states, args.depolarize, args.seed, progress=bar)
    except RuntimeError as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    ui.line(json.dumps(out) if args.json else summary_line(out))
    return 0
