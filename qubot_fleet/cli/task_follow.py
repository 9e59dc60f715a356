"""Following one task from the command line: `task submit --wait` and `task watch ID`.

Why a module: both commands wait the same way, with the same exit codes (0 completed, 1
failed or canceled) and the same answer to Ctrl-C: the task keeps running on the fleet, so
the user is told its id and how to cancel it (exit 130), never left guessing.
"""

from __future__ import annotations

import time
from typing import Any

from qubot_fleet.cli import ui
from qubot_fleet.cli.client import FleetClient, Refused, print_json, record_line

INTERRUPTED = 130
_NOT_YET = ("qubot-not-alive", "peer-not-alive")


def _where(rec: Any) -> str:
    """A change of the task in a few words: `underway on q02 (attempt 1)`."""
    return f"{rec.state}{f' on {rec.qubot}' if rec.qubot else ''} (attempt {rec.attempts})"


def exit_code(rec: Any) -> int:
    """0 for a completed task (or one not final yet), 1 for a failed or canceled one."""
    from qubot_fleet.contract.messages import UNSUCCESSFUL_STATES

    return 1 if rec.state in UNSUCCESSFUL_STATES else 0


def submit(client: FleetClient, request: Any, wait_for_qubot: float | None) -> Any:
    """Submit; with `wait_for_qubot` seconds, a pinned qubot or a peer not alive yet is
    waited for (the submit is retried) instead of refused at once."""
    deadline = None if wait_for_qubot is None else time.monotonic() + wait_for_qubot
    while True:
        try:
            return client.submit(request)
        except Refused as exc:
            if deadline is None or exc.error not in _NOT_YET or time.monotonic() >= deadline:
                raise
            time.sleep(0.25)  # polling the mainframe's answer, not synchronising a test


def follow(
    client: FleetClient, task_id: str, as_json: bool, timeout: float | None = None, duration: float | None = None
) -> int:
    """Show every change of the task until it is final (or for `duration` seconds: a watch
    that ends before the task does is no error, exit 0); its exit code. Past `timeout` a
    task not final is an error. Ctrl-C leaves the task running and says how to cancel it."""
    flag = "" if client.keys.fleet == "default" else f" --fleet {client.keys.fleet}"
    try:
        if as_json:
            final = client.watch_task(task_id, print_json, timeout=timeout, until=duration)
        else:
            with ui.progress(None, task_id) as bar:
                final = client.watch_task(task_id, lambda r: bar.show(_where(r)), timeout, duration)
            ui.line(record_line(final))
    except KeyboardInterrupt:
        ui.line(
            f"interrupted: {task_id} keeps running on the fleet; "
            f"`qubot-fleet task cancel {task_id}{flag}` cancels it, `qubot-fleet task watch {task_id}{flag}` follows it",
            err=True,
        )
        return INTERRUPTED
    return exit_code(final)
