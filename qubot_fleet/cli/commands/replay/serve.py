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
        default=("127.0.0.1", 8765),
        metavar="[HOST:]PORT",
        help="where to serve (default: 127.0.0.1:8765)",
    )


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.commands.replay.common import cli_errors
    from qubot_fleet.nodes.lifecycle import StopFlag
    from qubot_fleet.recording.serve import ReplayServer

    with cli_errors(args.file):
        try:
            server = ReplayServer(args.file, *args.foxglove)
        except OSError as exc:
            raise CliError(f"cannot serve on {args.foxglove[0]}:{args.foxglove[1]}: {exc}") from None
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
