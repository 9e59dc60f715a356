"""`qubot-fleet replay check FILE`: the traffic rules checked on a recording's states."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "check")
HELP = "check a recording against the traffic rules: vertex conflicts, swaps, waits (exit 1 on any conflict)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument
    from qubot_fleet.traffic.intervals import STATE_PERIOD_NS

    add_file_argument(parser)
    parser.add_argument("--json", action="store_true", help="one JSON object, with every interval")
    parser.add_argument(
        "--swap-window",
        type=float,
        default=STATE_PERIOD_NS / 1e9,
        metavar="S",
        help="in recordings without move times (contract 3), opposite moves at most S seconds apart are a swap "
        "(default %(default)s s); with move times a swap is two opposite moves at one instant",
    )


def run(args: argparse.Namespace) -> int:
    import json

    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors
    from qubot_fleet.recording.reader import Recording
    from qubot_fleet.recording.traffic_check import (
        CONFLICT_HEADERS,
        PAIR_HEADERS,
        QUBOT_HEADERS,
        SWAP_HEADERS,
        check_recording,
        conflict_rows,
        pair_rows,
        qubot_rows,
        summary_lines,
        swap_rows,
    )

    if not 0 <= args.swap_window <= 60:
        raise CliError(f"--swap-window {args.swap_window}: must be between 0 and 60 seconds")
    with cli_errors(args.file):  # a closed pipe (`| head`) ends quietly there too
        with Recording(args.file) as rec:
            report = check_recording(rec, int(args.swap_window * 1e9))
        if args.json:
            ui.line(json.dumps(report.to_json()))
            return 0 if report.ok else 1
        if not report.qubots:
            ui.line(f"no qubot states in {args.file}")
        else:
            ui.table(QUBOT_HEADERS, qubot_rows(report), title="qubots")
        if report.verdict.conflicts:
            ui.table(CONFLICT_HEADERS, conflict_rows(report), title="vertex conflicts")
        if report.verdict.swaps:
            ui.table(SWAP_HEADERS, swap_rows(report), title="swaps")
        if report.pairs:
            ui.table(PAIR_HEADERS, pair_rows(report), title="who waits for whom")
        for text in summary_lines(report):
            ui.line(text)
    return 0 if report.ok else 1
