"""`qubot-fleet replay recover BROKEN OUT`: an unfinished or cut recording made valid again."""

from __future__ import annotations

import argparse

COMMAND = ("replay", "recover")
HELP = "rewrite an unfinished or truncated recording as a valid file (exit 0: nothing lost, 1: data lost)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("broken", metavar="BROKEN", help="the unfinished or damaged MCAP file")
    from qubot_fleet.cli.flags import add_force

    parser.add_argument("out", metavar="OUT", help="the new, valid MCAP file")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.commands.replay.common import cli_errors
    from qubot_fleet.cli.flags import not_existing
    from qubot_fleet.recording.recover import recover

    not_existing(args.force, ("OUT", args.out))
    with cli_errors(args.broken):
        result = recover(args.broken, args.out)
    ui.line(result.describe(args.broken, args.out))
    return 1 if result.lost else 0
