"""`qubot-fleet task show ID`: one task in full, with its history."""

from __future__ import annotations

import argparse
from datetime import UTC

COMMAND = ("task", "show")
HELP = "show one task: params, state, result or error, and every transition (exit 1 if it failed or was canceled)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.client import add_client_arguments

    parser.add_argument(
        "task_id", metavar="ID", help="task id, e.g. t0001-3fa9c2, or t0001 for the mainframe's own ledger"
    )
    add_client_arguments(parser, json_help="print the TaskRecord as one JSON object")


def _when(ns: int) -> str:
    from datetime import datetime

    return datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + "Z"


def describe(rec) -> list[str]:  # rec: TaskRecord
    import json

    from qubot_fleet.cli.task_ops import retry_of

    origin = retry_of(rec)
    lines = [
        f"task      {rec.task_id}  (request {rec.request_id}" + (f"; a retry of {origin})" if origin else ")"),
        f"kind      {rec.kind}  priority {rec.priority}",
        f"params    {json.dumps(rec.params.model_dump(mode='json'))}",
        f"state     {rec.state}" + (f" on {rec.qubot}" if rec.qubot else "") + f"  attempts {rec.attempts}",
        f"created   {_when(rec.created_ns)}",
        f"updated   {_when(rec.updated_ns)}",
    ]
    if rec.result is not None:
        from qubot_fleet.cli.client import outcome

        lines.append(f"outcome   {outcome(rec)}")
        lines.append(f"result    {json.dumps(rec.result)}")
    if rec.error:
        lines.append(f"error     {rec.error}")
    return [*lines, "history"]


def history_rows(rec) -> list[list[str]]:  # rec: TaskRecord
    return [[_when(s.stamp_ns), s.state, f"attempt {s.attempt}", s.qubot or "", s.note or ""] for s in rec.history]


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.client import FleetClient, print_json
    from qubot_fleet.cli.task_follow import exit_code

    FleetClient.check_task_id(args.task_id)  # a bad id is one line before any network
    with FleetClient(args) as client:
        rec = client.get(args.task_id)
    if args.json:
        print_json(rec)
        return exit_code(rec)
    for text in describe(rec):
        ui.line(text)
    ui.table(["when", "state", "attempt", "qubot", "note"], history_rows(rec), header=False, indent=2)
    return exit_code(rec)
