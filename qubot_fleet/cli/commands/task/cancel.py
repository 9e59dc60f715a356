"""`qubot-fleet task cancel ID | --all | --qubot ID`: withdraw tasks that are not final."""

from __future__ import annotations

import argparse

COMMAND = ("task", "cancel")
HELP = "cancel a task, every task (--all) or a qubot's tasks (--qubot); a qubot running one is told to stop"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.client import add_client_arguments

    parser.add_argument(
        "task_id",
        nargs="?",
        default=None,
        metavar="ID",
        help="task id, e.g. t0001-3fa9c2, or t0001 for the mainframe's own ledger",
    )
    parser.add_argument("--all", action="store_true", help="every task that is not final")
    parser.add_argument("--qubot", default=None, metavar="ID", help="every task this qubot holds or is pinned to")
    add_client_arguments(parser, json_help="print the TaskRecord(s) as JSON (one per line)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.client import FleetClient, print_json, record_line
    from qubot_fleet.cli.flags import checked_id
    from qubot_fleet.cli.task_ops import cancel_where
    from qubot_fleet.contract.messages import FINAL_STATES

    if (args.task_id is not None) + args.all + (args.qubot is not None) != 1:
        raise CliError("name one of: a task ID, --all, or --qubot ID")
    if args.task_id is not None:
        FleetClient.check_task_id(args.task_id)  # a bad id is one line before any network
    qubot = checked_id(args.qubot, "qubot id") if args.qubot is not None else None
    with FleetClient(args) as client:
        if args.task_id is None:
            done = cancel_where(client, qubot)
            for rec in done:
                print_json(rec) if args.json else ui.line(record_line(rec))
            if not args.json:
                ui.line(f"{len(done)} task{'s' if len(done) != 1 else ''} canceled", err=True)
            return 0
        before = client.get(args.task_id)
        rec = before if before.state in FINAL_STATES else client.cancel(args.task_id)
    if args.json:
        print_json(rec)
    elif before.state in FINAL_STATES:
        ui.line(f"{rec.task_id} was already {rec.state}; nothing to cancel")
    else:
        ui.line(record_line(rec))
    return 0
