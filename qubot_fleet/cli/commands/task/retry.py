"""`qubot-fleet task retry ID`: a failed or canceled task submitted again, as a new task
linked to the old one (its request id names it)."""

from __future__ import annotations

import argparse

COMMAND = ("task", "retry")
HELP = "submit a failed or canceled task again (a new task, linked to the old one)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.client import add_client_arguments

    parser.add_argument(
        "task_id",
        metavar="ID",
        help="the failed or canceled task, e.g. t0001-3fa9c2, or t0001 for the mainframe's own ledger",
    )
    parser.add_argument("--wait", action="store_true", help="follow the new task; exit 0 completed, 1 otherwise")
    add_client_arguments(parser, json_help="print the new TaskRecord as JSON")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.client import FleetClient, print_json, record_line
    from qubot_fleet.cli.task_follow import follow
    from qubot_fleet.cli.task_ops import retry

    FleetClient.check_task_id(args.task_id)
    with FleetClient(args) as client:
        rec = retry(client, args.task_id)
        if args.wait:
            return follow(client, rec.task_id, args.json)
    print_json(rec) if args.json else ui.line(f"retry of {args.task_id}: {record_line(rec)}")
    return 0
