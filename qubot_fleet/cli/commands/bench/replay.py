"""`qubot-fleet bench replay FILE`: our reader's rate against a bare mcap reader loop."""

from __future__ import annotations

import argparse

COMMAND = ("bench", "replay")
HELP = "read rate of the replay reader against a bare mcap reader loop over the same file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="an MCAP recording")
    parser.add_argument("--repeat", type=int, default=3, help="passes per reader; the best counts (default 3)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench.replay import HEADERS, measure, rows
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors
    from qubot_fleet.recording.reader import Recording

    if args.repeat < 1:
        raise CliError(f"--repeat must be at least 1, got {args.repeat}")
    with cli_errors(args.file):
        with Recording(args.file) as rec:
            size, complete = rec.size, rec.complete
        if not complete:
            raise CliError(f"{args.file}: unfinished (no summary); run `qubot-fleet replay recover` first")
        with ui.progress(None, "bench replay") as bar:
            runs = measure(args.file, args.repeat, bar)
    reader, messages, best, rate, mib, ratio = HEADERS
    ui.table(
        [reader, ui.right(messages, 9), ui.right(best, 8), ui.right(rate, 10), ui.right(mib, 7), ratio],
        rows(runs, size),
        title=f"file: {args.file} ({size} bytes), best of {args.repeat}",
    )
    return 0
