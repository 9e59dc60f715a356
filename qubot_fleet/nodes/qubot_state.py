"""The QubotState a qubot publishes every tick, encoded without a pydantic round trip.

Why: at 10 Hz a state is the one message every qubot sends all the time, and building
a `QubotState` model, validating it and dumping it was most of a tick's Python work
(256 qubots on 2 cores, docs/performance.md). What does not change in a process (its
id, world and kinds) is validated once, through the model, when the encoder is made;
what changes per tick comes from the runtime as ints, a status of `QubotStatus` and ids
that were validated on their way in, so it needs no checking again. The bytes are the
ones `QubotState.model_dump_json()` gives for the same values (the field order of the
model, compact separators, UTF-8): tests/test_qubot_state.py holds the two side by side
and validates the payload against the published JSON Schema.

What a qubot receives is still decoded and validated by the contract (mesh.rpc,
contract.codec); only its own output skips the model.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, get_args

from qubot_fleet.contract import messages as m

__all__ = ["StateEncoder"]

_DUMPS = json.JSONEncoder(separators=(",", ":"), ensure_ascii=False).encode


class StateEncoder:
    """One qubot's state payloads: `payload()` the JSON object, `encode()` its bytes."""

    def __init__(self, qubot_id: str, world: str | None, kinds: Sequence[str]) -> None:
        # the constant fields pass through the model once (ValidationError if they are bad)
        m.QubotState(id=qubot_id, seq=0, stamp_ns=0, cell=(0, 0), status="idle", world=world, kinds=list(kinds))
        self._id = qubot_id
        self._world = world
        self._kinds = list(kinds)
        self._statuses = frozenset(get_args(m.QubotStatus))

    def payload(
        self,
        seq: int,
        stamp_ns: int,
        cell: Sequence[int],
        status: str,
        task_id: str | None = None,
        goal: Sequence[int] | None = None,
        rejected: Mapping[str, int] | None = None,
        decisions: Mapping[str, int] | None = None,
    ) -> dict[str, Any]:
        if status not in self._statuses:  # a programming error, not input: fail loudly
            raise ValueError(f"status {status!r} is not a QubotStatus")
        return {
            "id": self._id,
            "seq": int(seq),
            "stamp_ns": int(stamp_ns),
            "cell": [int(cell[0]), int(cell[1])],
            "status": status,
            "task_id": task_id,
            "world": self._world,
            "goal": None if goal is None else [int(goal[0]), int(goal[1])],
            "kinds": self._kinds,
            "rejected": {str(k): int(v) for k, v in (rejected or {}).items()},
            "decisions": {str(k): int(v) for k, v in (decisions or {}).items()},
        }

    def encode(self, *args: Any, **kwargs: Any) -> bytes:
        """`payload(...)` as the bytes on the wire."""
        return _DUMPS(self.payload(*args, **kwargs)).encode()
