"""`qubot-fleet replay cat FILE`: the messages, as lines or JSON lines, in log-time order."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "cat")
HELP = "print a recording's messages (lines, or JSON lines with --json)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument

    add_file_argument(parser)
    parser.add_argument("--topics", metavar="REGEX", help="only channels whose topic matches (re.search)")
    parser.add_argument(
        "--start", metavar="T", help="from T: seconds from the start (12.5), ns since the epoch, or ISO 8601"
    )
    parser.add_argument("--end", metavar="T", help="until T (exclusive), same forms as --start")
    parser.add_argument("--json", action="store_true", help="JSON lines: topic, times, sequence, schema, message")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.commands.replay.common import cli_errors, note_skipped
    from qubot_fleet.recording.cat import as_json, as_line, parse_time
    from qubot_fleet.recording.reader import Recording, topic_filter

    with cli_errors(args.file):
        topics = topic_filter(args.topics)
        with Recording(args.file) as rec:
            first = rec.first_log_time() if (args.start or args.end) else None
            start = parse_time(args.start, first) if args.start else None
            end = parse_time(args.end, first) if args.end else None
            out = sys.stdout  # written directly: a recording may hold millions of lines
            for item in rec.messages(topics=topics, start_ns=start, end_ns=end):
                out.write((json.dumps(as_json(item), separators=(",", ":")) if args.json else as_line(item)) + "\n")
            out.flush()
            note_skipped(rec)
            scan_end = rec.scan_end
            if scan_end is not None and scan_end.state != "complete":
                note = f"note: {args.file} is {scan_end.describe()}; `qubot-fleet replay recover` writes a valid copy"
                ui.line(note, err=True)
    return 0
