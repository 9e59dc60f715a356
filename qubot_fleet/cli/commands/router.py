"""`qubot-fleet router`: run a zenoh router on this host (the process is `nodes/router.py`)."""

from __future__ import annotations

import argparse

COMMAND = ("router",)
HELP = "run a zenoh router (one per host; processes connect to it)"


# The node module is imported only when this command is the one asked for.
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.nodes import router

    router.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.nodes import router

    return router.run(args)
