"""`qubot-fleet traffic clear QUBOT`: free the cells a stopped qubot still holds."""

from __future__ import annotations

import argparse

COMMAND = ("traffic", "clear")
HELP = "free the cells of a qubot that is gone or offline (its cell stays blocked until then); refused for live ones"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.client import add_client_arguments

    parser.add_argument("qubot", metavar="QUBOT", help="the stopped qubot, e.g. q03")
    add_client_arguments(parser, json_help="print the TrafficTable after the clear as JSON")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.client import FleetClient, print_json
    from qubot_fleet.cli.flags import checked_id
    from qubot_fleet.contract.traffic import TrafficTable

    qubot = checked_id(args.qubot, "qubot id")
    with FleetClient(args) as client:
        table = client.call(f"{client.keys.mainframe_traffic_table}?clear={qubot}", TrafficTable)
    if args.json:
        print_json(table)
    else:
        ui.line(f"{qubot}'s cells are free; {len(table.holders)} qubots hold cells")
    return 0
