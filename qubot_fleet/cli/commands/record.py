"""`qubot-fleet record`: record a fleet's mesh traffic to MCAP, without a mainframe
(the process is `nodes/recorder/node.py`; here it gets a progress line)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from contextlib import ExitStack
from typing import Any

COMMAND = ("record",)
HELP = "record everything on a fleet's mesh to an MCAP file (Ctrl-C finishes the file)"


# The node module is imported only when this command is the one asked for.
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.nodes.recorder import node

    node.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.nodes.recorder import node

    with ExitStack() as stack:

        def display(opts: Any) -> Callable[[dict[str, Any]], None]:
            bar = stack.enter_context(ui.progress(None, "recording", every=opts.status_every))
            return lambda s: bar.show(node.stats_line(s))

        return node.run(args, on_stats=display)
    return 0  # not reached: ExitStack passes every exception on
