"""`qubot-fleet mesh list`: every key heard for a while, its kind and rate, and the tokens."""

from __future__ import annotations

import argparse

COMMAND = ("mesh", "list")
HELP = "list the keys heard on the mesh (kind, count, rate) and every liveliness token"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.commands.mesh.common import add_watch_arguments

    add_watch_arguments(parser, "**", 3.0)


def run(args: argparse.Namespace) -> int:
    import time

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.client import print_json
    from qubot_fleet.cli.commands.mesh.common import client
    from qubot_fleet.mesh.inspect import Rates, liveliness_tokens, token_row, watch
    from qubot_fleet.nodes.lifecycle import StopFlag

    stop = StopFlag()
    rates = Rates()
    with client(args) as c:
        t0 = time.monotonic()
        watch(c.session, args.keyexpr, time.monotonic, stop, lambda s: rates.add(s.key, s.t, len(s.payload)),
              duration=args.duration)  # fmt: skip
        window = time.monotonic() - t0
        tokens = [token_row(t) for t in liveliness_tokens(c.session, timeout=min(2.0, args.duration or 2.0))]
    keys = rates.rows(window)
    if args.json:
        print_json({"window_s": round(window, 3), "keys": keys, "tokens": tokens})
        return 0
    cols: list[str | ui.Column] = ["key", "kind", "count", ui.right("Hz"), ui.right("B/s")]
    rows = [[k["key"], k["kind"], k["count"], f"{k['hz']:.1f}", f"{k['bytes_per_s']:.0f}"] for k in keys]
    ui.table(cols, rows, title=f"{len(keys)} keys heard in {window:.1f} s on {args.keyexpr}")
    ui.table(["liveliness token", "what", "detail"], [[t["token"], t["what"], t["detail"]] for t in tokens],
             title=f"{len(tokens)} liveliness tokens")  # fmt: skip
    return 0
