"""`qubot-fleet mainframe`: the fleet's dispatcher, task ledger and recorder, as one process
(the process is `nodes/mainframe/process.py`)."""

from __future__ import annotations

import argparse

COMMAND = ("mainframe",)
HELP = "run the mainframe: hand out tasks by auction, keep the ledger, record the mesh to MCAP"


# The node module is imported only when this command is the one asked for.
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.nodes.mainframe import process

    process.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.nodes.mainframe import process

    return process.run(args)
