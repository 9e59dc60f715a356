"""`qubot-fleet replay export FILE --to DIR`: a CSV or JSONL file per message type."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "export")
HELP = "write a file per message type (qubot states, tasks, sensor readings, events, ...) as CSV or JSON lines"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument

    add_file_argument(parser)
    parser.add_argument(
        "-o",
        "--out",
        "--to",
        dest="to",
        required=True,
        metavar="DIR",
        help="output folder (created if missing); --to is the old name",
    )
    parser.add_argument("--format", choices=("csv", "jsonl"), default="csv", help="default: csv")
    parser.add_argument("--topics", metavar="REGEX", help="only channels whose topic matches")


def run(args: argparse.Namespace) -> int:
    import os

    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors, note_skipped
    from qubot_fleet.recording.export import export
    from qubot_fleet.recording.reader import Recording, topic_filter

    if os.path.exists(args.to) and not os.path.isdir(args.to):
        raise CliError(f"--out {args.to}: exists and is not a folder")
    with cli_errors(args.file):
        topics = topic_filter(args.topics)
        with Recording(args.file) as rec:
            try:
                files = export(rec, args.to, args.format, topics)
            except OSError as exc:
                raise CliError(f"cannot write to {args.to}: {exc.strerror or exc}") from None
            note_skipped(rec)
    for name, rows in sorted(files.items()):
        ui.line(f"{os.path.join(args.to, name)}  {rows} row{'s' if rows != 1 else ''}")
    if not files:
        ui.line(f"nothing to export from {args.file}")
    return 0
