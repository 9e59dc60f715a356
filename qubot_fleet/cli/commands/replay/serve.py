"""`qubot-fleet replay serve FILE`: a recording served to Foxglove, with play, pause and seek."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "serve")
HELP = "serve a recording over the Foxglove WebSocket protocol (Foxglove plays, pauses and seeks it)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.replay.common import add_file_argument
    from qubot_fleet.cli.flags import address

    add_file_argument(parser)
    parser.add_argument(
        "--foxglove",
        type=address,
        default=None,
        metavar="[HOST:]PORT",
        help="where to serve (default: 127.0.0.1:8765, or the next free port; 0: any free port)",
    )
    parser.add_argument("--layout", metavar="FILE", help="also write a Foxglove layout for this recording's fleet")
    parser.add_argument("--force", action="store_true", help="replace an existing --layout file")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors
    from qubot_fleet.nodes.lifecycle import StopFlag
    from qubot_fleet.ops.local_fleet import PlanError, default_foxglove_address
    from qubot_fleet.recording.serve import ReplayServer

    where, note = args.foxglove, None
    if where is None:  # the default port, or the next free one (and the user is told)
        try:
            where, note = default_foxglove_address()
        except PlanError as exc:
            raise CliError(str(exc)) from None
    if args.layout:  # before the server starts: a refused file costs nothing
        from qubot_fleet.cli.layout_file import layout_of_recording, write_layout

        with cli_errors(args.file):
            layout = layout_of_recording(args.file)
        ui.line(f"layout: {write_layout(args.layout, layout, args.force)} (Foxglove: Import layout)")
    failure = None
    with cli_errors(args.file):
        try:
            server = ReplayServer(args.file, *where)
        except OSError as exc:  # a CliError raised here would read as a damaged file
            failure = f"cannot serve {args.file}: {exc}"
    if failure is not None:
        raise CliError(failure)
    if note:
        ui.line(note, err=True)
    stop = StopFlag()
    ui.line(f"serving {args.file} at {server.url} (Foxglove: Open connection, Foxglove WebSocket)")
    try:
        while not stop.wait(0.5) and server.alive:
            pass
    finally:
        server.close()
    if server.failed is not None:
        ui.line(f"qubot-fleet: error: {args.file}: the player stopped ({server.failed})", err=True)
        return 1
    ui.line(f"replay serve finished: {server.sent} messages sent")
    return 0
