"""`qubot-fleet qnet`: the simulated quantum network (the process is `nodes/qnet.py`)."""

from __future__ import annotations

import argparse

COMMAND = ("qnet",)
HELP = "run the simulated quantum network: noisy qubit relay, Bell-pair source, optional eavesdropper"


# The node module is imported only when this command is the one asked for.
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.nodes import qnet

    qnet.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.nodes import qnet

    return qnet.run(args)
