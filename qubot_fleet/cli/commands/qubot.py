"""`qubot-fleet qubot`: run one quantum robot on the mesh (the process is `nodes/qubot.py`)."""

from __future__ import annotations

import argparse

COMMAND = ("qubot",)
HELP = "run one qubot (MQCU, controller/actuator, sensors) that bids for and executes tasks"


# The node module is imported only when this command is the one asked for: `qubot-fleet
# --help` reads every command's flags, and must not load a robot to do so.
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.nodes import qubot

    qubot.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.nodes import qubot

    return qubot.run(args)
