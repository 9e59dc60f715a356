"""`qubot-fleet replay export FILE DIR`: a CSV or JSONL file per message type, or a rosbag2."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "export")
HELP = "write a file per message type (CSV or JSON lines), or the fleet as a ROS 2 bag (rosbag2)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument

    add_file_argument(parser)
    parser.add_argument("dir", nargs="?", metavar="DIR", help="output folder (or give it as --out)")
    parser.add_argument("-o", "--out", "--to", dest="to", metavar="DIR", help="output folder; --to is the old name")
    parser.add_argument(
        "--format",
        choices=("csv", "jsonl", "rosbag2"),
        default="csv",
        help="default: csv; rosbag2: a new folder ROS 2 opens (needs the ros2 extra; docs/ros2.md)",
    )
    parser.add_argument("--topics", metavar="REGEX", help="only channels whose topic matches (csv, jsonl)")


def run(args: argparse.Namespace) -> int:
    import os

    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors, note_skipped
    from qubot_fleet.cli.flags import needs
    from qubot_fleet.recording.reader import Recording, topic_filter

    folder = args.to or args.dir
    if not folder or (args.to and args.dir):
        raise CliError("give the output folder once: replay export FILE DIR (or --out DIR)")
    needs("rosbags", "ros2", "--format rosbag2", args.format == "rosbag2")
    if args.format == "rosbag2" and os.path.exists(folder):
        raise CliError(f"{folder} exists: a rosbag2 is written into a new folder")
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise CliError(f"--out {folder}: exists and is not a folder")
    with cli_errors(args.file):
        topics = topic_filter(args.topics)
        with Recording(args.file) as rec:
            try:
                if args.format == "rosbag2":
                    from qubot_fleet.recording.rosbag2 import export_rosbag2

                    files = export_rosbag2(rec, folder)
                else:
                    from qubot_fleet.recording.export import export

                    files = export(rec, folder, args.format, topics)
            except OSError as exc:
                raise CliError(f"cannot write to {folder}: {exc.strerror or exc}") from None
            note_skipped(rec)
    unit = "message" if args.format == "rosbag2" else "row"
    for name, rows in sorted(files.items()):
        where = name if args.format == "rosbag2" else os.path.join(folder, name)
        ui.line(f"{where}  {rows} {unit}{'s' if rows != 1 else ''}")
    if not files:
        ui.line(f"nothing to export from {args.file}")
    elif args.format == "rosbag2":
        ui.line(f"rosbag2 in {folder} (ros2 bag info {folder})")
    return 0
