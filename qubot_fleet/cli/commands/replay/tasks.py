"""`qubot-fleet replay tasks FILE`: every task's life rebuilt from the log."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "tasks")
HELP = "every task's life from a recording: states, times, qubot, attempts"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument

    add_file_argument(parser)
    parser.add_argument("--json", action="store_true", help="one JSON object per task (JSON lines)")


def run(args: argparse.Namespace) -> int:
    import json

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.commands.replay.common import cli_errors, note_skipped
    from qubot_fleet.recording.reader import Recording
    from qubot_fleet.recording.tasks import TASK_HEADERS, TaskBook, build, summary_line, task_rows

    with cli_errors(args.file):
        with Recording(args.file) as rec:
            book = build(rec.messages(topics=TaskBook.wants))
            note_skipped(rec)
        if args.json:
            for life in book.lives():
                ui.line(json.dumps(life.to_json(), default=str))
        elif not book.tasks:
            ui.line("no tasks in this recording")
        else:
            ui.table(TASK_HEADERS, task_rows(book))
            ui.line(summary_line(book))
    return 0
