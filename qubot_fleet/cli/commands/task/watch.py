"""`qubot-fleet task watch [ID]`: task changes as they happen (JSON lines with --json).

With an ID it prints the task's current record, then every change, and exits when the
task is final (0 if it completed, 1 otherwise) or after --duration seconds (0: the task
goes on). Without one it follows every task of the fleet until Ctrl-C or --duration.
"""

from __future__ import annotations

import argparse

COMMAND = ("task", "watch")
HELP = "follow one task until it is final, or every task live"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.client import add_client_arguments

    parser.add_argument("task_id", nargs="?", default=None, metavar="ID", help="the task to follow (default: all)")
    parser.add_argument("--events", action="store_true", help="also print the qubots' TaskEvents")
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="stop after S seconds (exit 0, the task goes on)"
    )
    add_client_arguments(parser, json_help="print one JSON object per change (JSON lines)")


def _event_line(ev) -> str:  # ev: TaskEvent
    from qubot_fleet.cli.client import progress_text, short

    if ev.event == "progress":
        counts = ev.progress.model_dump(exclude_none=True) if ev.progress is not None else {}
        extra = progress_text({**(ev.detail or {}), **counts})
    else:
        extra = ev.error or short(ev.result if ev.event == "completed" else ev.detail, 100)
    return f"  {ev.qubot} {ev.event} {ev.task_id} attempt {ev.attempt}" + (f" {extra}" if extra != "-" else "")


def run(args: argparse.Namespace) -> int:
    import time

    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.client import FleetClient, print_json, record_line
    from qubot_fleet.contract.messages import TaskEvent, TaskRecord
    from qubot_fleet.nodes.lifecycle import StopFlag

    if args.task_id is not None:
        FleetClient.check_task_id(args.task_id)  # a bad id is one line before any network
    stop = StopFlag()
    if args.duration is not None and args.duration <= 0:
        raise CliError(f"--duration must be > 0, got {args.duration:g}")
    end = None if args.duration is None else time.monotonic() + args.duration
    with FleetClient(args) as client:
        events = client.subscribe(client.keys.all_events, TaskEvent) if args.events else None
        try:
            if args.task_id is not None:
                from qubot_fleet.cli.task_follow import follow

                return follow(client, args.task_id, args.json, duration=args.duration)
            client.list()  # fails with one line when no mainframe answers
            with client.subscribe(client.keys.all_tasks, TaskRecord) as records:
                while not stop.is_set() and (end is None or time.monotonic() < end):
                    rec = records.next(0.1)
                    if rec is not None:
                        print_json(rec) if args.json else ui.line(record_line(rec))
                    while events is not None:
                        ev = events.next(0)
                        if ev is None:
                            break
                        print_json(ev) if args.json else ui.line(_event_line(ev))
        except BrokenPipeError:  # `task watch | head`: the reader left
            import os
            import sys

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        finally:
            if events is not None:
                events.__exit__()
    return 0
