"""`qubot-fleet deploy foxglove-layout`: the Foxglove layout of a fleet, for Import layout."""

from __future__ import annotations

import argparse

COMMAND = ("deploy", "foxglove-layout")
HELP = "write the Foxglove layout of a fleet (its name, its qubots' plots, click-to-navigate)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--out", required=True, metavar="FILE", help="the layout file to write")
    parser.add_argument("--fleet", default="default", help="fleet name (default: default)")
    parser.add_argument("--qubots", type=int, default=4, metavar="N", help="qubots q01..qNN as launch names them")
    parser.add_argument("--ids", metavar="ID,ID", help="qubot ids instead of --qubots, comma-separated")
    parser.add_argument("--map", default="rooms_with_corridor", metavar="NAME|FILE", help="world the camera frames")
    parser.add_argument("--no-goals", action="store_true", help="no click-to-navigate (a read-only or replay view)")
    parser.add_argument("--force", action="store_true", help="replace an existing FILE")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.flags import checked_id, world
    from qubot_fleet.cli.layout_file import write_layout
    from qubot_fleet.ops.fleet_plan import qubot_ids
    from qubot_fleet.recording.layout import fleet_layout

    checked_id(args.fleet, "fleet")
    if args.ids:
        ids = [checked_id(q.strip(), "qubot id") for q in args.ids.split(",") if q.strip()]
    elif 0 <= args.qubots <= 256:
        ids = qubot_ids(args.qubots)
    else:
        raise CliError(f"--qubots must be between 0 and 256, not {args.qubots}")
    layout = fleet_layout(args.fleet, ids, world(args.map), goals=not args.no_goals)
    path = write_layout(args.out, layout, args.force)
    ui.line(f"{path}: layout of fleet {args.fleet!r}, {len(ids)} qubots (Foxglove: Layouts, Import from file)")
    return 0
