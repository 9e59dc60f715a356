"""`qubot-fleet mesh echo KEYEXPR`: every sample, decoded per the contract (or as ROS 2 CDR)."""

from __future__ import annotations

import argparse

COMMAND = ("mesh", "echo")
HELP = "print every sample of a key expression, decoded (contract messages, ROS 2 messages)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.mesh.common import add_watch_arguments

    add_watch_arguments(parser, None, None)
    parser.add_argument("--count", type=int, default=None, metavar="N", help="stop after N samples")


def run(args: argparse.Namespace) -> int:
    import json
    import time

    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.client import print_json
    from qubot_fleet.cli.commands.mesh.common import client
    from qubot_fleet.mesh.inspect import Seen, decoded, watch
    from qubot_fleet.nodes.lifecycle import StopFlag

    if args.count is not None and args.count < 1:
        raise CliError(f"--count must be >= 1, got {args.count}")
    stop = StopFlag()

    def show(sample: Seen) -> None:
        item = decoded(sample)
        if args.json:
            print_json(item)
            return
        body = item.get("message", item.get("error", item.get("base64", "")))
        ui.line(f"{item['key']} [{item['kind']}] {json.dumps(body, separators=(',', ':'), default=str)}")

    with client(args) as c:
        n = watch(c.session, args.keyexpr, time.monotonic, stop, show, duration=args.duration, count=args.count)
    if n == 0 and not stop.is_set() and args.duration is not None:
        ui.line(f"no samples on {args.keyexpr} within {args.duration:g} s", err=True)
        return 1
    return 0
