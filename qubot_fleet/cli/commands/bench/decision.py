"""`qubot-fleet bench decision`: a qubot's Durr-Hoyer decision, its rounds' gates run every
time against the reused noiseless round registers, and with noise (`bench.decision`)."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError

COMMAND = ("bench", "decision")
HELP = "time a qubot's planning decision: every round's gates vs reused noiseless rounds, and with noise"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--actions", type=int, nargs="+", default=[4, 5, 8], metavar="N", help="default 4 5 8")
    parser.add_argument("--decisions", type=int, default=200, help="seeded decisions per path (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the action costs (default 0)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench.decision import HEADERS, NOISY, rows, time_decisions
    from qubot_fleet.cli import ui

    if any(not 2 <= n <= 64 for n in args.actions):
        raise CliError(f"--actions must be in 2..64, got {args.actions}")
    if args.decisions < 1:
        raise CliError(f"--decisions must be >= 1, got {args.decisions}")
    with ui.progress(None, "bench decision") as bar:
        bar.update(text=f"{args.decisions} decisions x 3 paths x {len(args.actions)} sizes", force=True)
        timings = time_decisions(args.actions, args.decisions, args.seed)
    ui.table(
        [ui.right(h) for h in HEADERS],
        rows(timings),
        title=f"one Durr-Hoyer decision on the decision QCU, ms; noisy: {NOISY}, every gate run",
        rule=True,
    )
    return 0
