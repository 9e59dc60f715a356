"""What `task cancel --all/--qubot`, `task retry` and `task list --wide/--fields` do beyond
one query, so their command modules stay doorways.

Why a retry is linked by its request id (`<old task>-retry-<random>`): the link then needs
no new field in the wire contract, and `task show` of the new task names the old one.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable
from typing import Any

from qubot_fleet.cli import CliError
from qubot_fleet.cli.client import FleetClient, ago, outcome, short

RETRY_MARK = "-retry-"


def cancel_where(client: FleetClient, qubot: str | None) -> list[Any]:
    """Cancel every task that is not final (only those held by or pinned to `qubot` when
    given); the records after the cancel, oldest first."""
    from qubot_fleet.contract.messages import FINAL_STATES

    live = [r for r in client.list(limit=100_000).tasks if r.state not in FINAL_STATES]
    if qubot is not None:
        live = [r for r in live if qubot in (r.qubot, r.pinned)]
    return [client.cancel(r.task_id) for r in live]


def retry(client: FleetClient, task_id: str) -> Any:
    """Submit a failed or canceled task again (same kind, params, priority and pin) as a
    new task whose request id names the old one."""
    from qubot_fleet.contract.messages import UNSUCCESSFUL_STATES, TaskRequest

    old = client.get(task_id)
    if old.state not in UNSUCCESSFUL_STATES:
        raise CliError(f"{task_id} is {old.state}: only a failed or canceled task can be retried")
    request = TaskRequest(
        request_id=f"{old.task_id}{RETRY_MARK}{uuid.uuid4().hex[:8]}",
        kind=old.kind,
        params=old.params,
        priority=old.priority,
        qubot=old.pinned,
    )
    return client.submit(request)


def retry_of(rec: Any) -> str | None:
    """The task a retry was made from, read from its request id (None if not a retry)."""
    head, mark, _ = rec.request_id.partition(RETRY_MARK)
    return head if mark else None


COLUMNS: dict[str, tuple[str, Callable[[Any], str]]] = {
    "task": ("TASK", lambda r: r.task_id),
    "state": ("STATE", lambda r: r.state),
    "kind": ("KIND", lambda r: r.kind),
    "qubot": ("QUBOT", lambda r: r.qubot or "-"),
    "pinned": ("PINNED", lambda r: r.pinned or "-"),
    "priority": ("PRIO", lambda r: str(r.priority)),
    "attempts": ("ATT", lambda r: str(r.attempts)),
    "created": ("CREATED", lambda r: ago(r.created_ns)),
    "updated": ("UPDATED", lambda r: ago(r.updated_ns)),
    "request": ("REQUEST", lambda r: r.request_id),
    "params": ("PARAMS", lambda r: short(r.params, 36)),
    "outcome": ("OUTCOME", outcome),
}
DEFAULT = ("task", "state", "kind", "qubot", "priority", "attempts", "updated", "params", "outcome")
WIDE = tuple(COLUMNS)


def fields(text: str | None, wide: bool) -> tuple[str, ...]:
    """The columns `--fields a,b` names (checked), else all with `--wide`, else the default."""
    if text is None:
        return WIDE if wide else DEFAULT
    names = tuple(f.strip() for f in text.split(",") if f.strip())
    unknown = [n for n in names if n not in COLUMNS]
    if unknown or not names:
        raise CliError(f"--fields: unknown {', '.join(unknown) or '(none given)'} (known: {', '.join(COLUMNS)})")
    return names


def rows(records: list[Any], names: tuple[str, ...], wide: bool) -> tuple[list[str], list[list[str]]]:
    """(headers, rows) of the task table; `wide` keeps params whole."""
    getters = {
        **{n: g for n, (_, g) in COLUMNS.items()},
        **({"params": lambda r: short(r.params, 10_000)} if wide else {}),
    }
    return [COLUMNS[n][0] for n in names], [[getters[n](r) for n in names] for r in records]
