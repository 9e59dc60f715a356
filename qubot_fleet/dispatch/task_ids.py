"""Task ids: a number in the ledger's order and the ledger's epoch, `t0001-3fa9c2`.

Why the epoch: a qubot remembers the (task id, attempt) pairs it ran, so that a
restarted mainframe re-sending an Assignment gets a duplicate Ack and the final event
again instead of a second run. A mainframe started on a fresh ledger would count from
`t0001` again, and every qubot that outlived the old ledger would answer its new tasks
with the old ones' results. The epoch is drawn once when a ledger file is created and
kept in it, so ids never repeat across ledgers (recordings and logs that span two
ledgers keep them apart too), and a restart on the same ledger keeps its ids.
Records of a ledger made before epochs existed keep their plain ids (`t0001`). A short
id (`t0001`) asked of a mainframe names that task of its own ledger's epoch when no
task has the plain id, so people can still type the short form.
"""

from __future__ import annotations

import re
import secrets

EPOCH_CHARS = 6  # hex digits: two ledgers share an epoch with probability 1 in 16.7 million
_ID_RE = re.compile(r"^t(\d+)(?:-([0-9a-f]+))?$")


def new_epoch() -> str:
    return secrets.token_hex(EPOCH_CHARS // 2)


def mint(number: int, epoch: str) -> str:
    """The id of a ledger's `number`-th task (within `tasks.params.ID_PATTERN`)."""
    return f"t{number:04d}-{epoch}" if epoch else f"t{number:04d}"


def in_epoch(task_id: str, epoch: str) -> str | None:
    """The full id a short one (`t0001`, as people type it) names in this epoch, or None."""
    match = _ID_RE.match(task_id)
    if match is None or match.group(2) is not None or not epoch:
        return None
    return mint(int(match.group(1)), epoch)


def number(task_id: str) -> int | None:
    """A task id's place in its ledger's order, or None for an id this module did not mint."""
    match = _ID_RE.match(task_id)
    return int(match.group(1)) if match else None
