"""`qubot-fleet mesh hz KEYEXPR`: each key's rate from its arrival periods, every second."""

from __future__ import annotations

import argparse

COMMAND = ("mesh", "hz")
HELP = "print the rate of every key a key expression matches (mean, min, max and spread of periods)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.mesh.common import add_watch_arguments

    add_watch_arguments(parser, None, None)


def run(args: argparse.Namespace) -> int:
    import time

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.client import print_json
    from qubot_fleet.cli.commands.mesh.common import client
    from qubot_fleet.mesh.inspect import Rates, watch
    from qubot_fleet.nodes.lifecycle import StopFlag

    stop = StopFlag()
    rates = Rates()

    def report(_now: float) -> None:
        periods = rates.periods()
        if args.json:
            print_json({"rates": periods})
            return
        for key, p in periods.items():
            ui.line(
                f"{key}: average rate {p['hz']:.3f} Hz  min {p['min_s']:.3f} s  max {p['max_s']:.3f} s  "
                f"std dev {p['std_s']:.5f} s  window {p['window']:.0f}"
            )

    with client(args) as c:
        n = watch(c.session, args.keyexpr, time.monotonic, stop, lambda s: rates.add(s.key, s.t, len(s.payload)),
                  duration=args.duration, on_tick=report)  # fmt: skip
    if n < 2 and not stop.is_set() and args.duration is not None:
        ui.line(f"fewer than 2 samples on {args.keyexpr} within {args.duration:g} s: no rate", err=True)
        return 1
    report(time.monotonic())
    return 0
