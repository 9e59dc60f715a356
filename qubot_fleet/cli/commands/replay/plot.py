"""`qubot-fleet replay plot FILE -o out.png`: paths on the map and a task timeline."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "plot")
HELP = "draw each qubot's path on the map and a task timeline (PNG; needs the plot extra)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument

    add_file_argument(parser)
    from qubot_fleet.cli.flags import add_force

    parser.add_argument("-o", "--out", required=True, metavar="PNG", help="output image")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    import os

    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors
    from qubot_fleet.cli.flags import needs, new_files
    from qubot_fleet.recording.plot import collect, draw
    from qubot_fleet.recording.reader import Recording

    new_files(args.force, ("--out", args.out))
    needs("matplotlib", "plot", "replay plot")
    with cli_errors(args.file), Recording(args.file) as rec:
        data = collect(rec)
    try:
        draw(data, args.out, os.path.basename(args.file))
    except OSError as exc:
        raise CliError(f"cannot write {args.out}: {exc.strerror or exc}") from None
    ui.line(f"wrote {args.out}: {len(data.paths)} qubot paths, {len(data.book.tasks)} tasks")
    return 0
