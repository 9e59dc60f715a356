"""`qubot-fleet traffic show`: who holds which cell, who waits for whom."""

from __future__ import annotations

import argparse

COMMAND = ("traffic", "show")
HELP = "the traffic schedule: each qubot's cell, grants, status and whom it waits for"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.client import add_client_arguments

    add_client_arguments(parser, json_help="print the TrafficTable as JSON")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli.client import FleetClient, print_json
    from qubot_fleet.cli.traffic_view import print_table
    from qubot_fleet.contract.traffic import TrafficTable

    with FleetClient(args) as client:
        table = client.call(client.keys.mainframe_traffic_table, TrafficTable)
    if args.json:
        print_json(table)
    else:
        print_table(table)
    return 0
