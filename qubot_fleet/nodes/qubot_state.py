"""The QubotState a qubot publishes every tick, encoded without a pydantic model.

Why: the state is the one message every qubot sends all the time (every tick, and the
moment it moves), so its hot path is kept free of needless validation and copies. What does not change in
a process (its id, world and kinds) is validated once, through the model, when the
encoder is made, and encoded once; what changes per tick comes from the runtime as
ints, a `QubotStatus` and a task id that was validated on its way in, and is formatted
into that. The bytes are the ones `QubotState.model_dump_json()` gives for the same
values: tests/test_qubot_state.py holds the two side by side and validates the payload
against the published JSON Schema.

Measured (docs/performance.md): 10.2 us a state against 10.9 us for model + dump, best
of 15 x 2000 on this machine. pydantic-core was never the cost of a tick; the saving is
small, and this module is kept because it is exact, tested and allocates less.

What a qubot receives is still decoded and validated by the contract (mesh.rpc,
contract.codec); only its own output skips the model.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import get_args

from qubot_fleet.contract import messages as m
from qubot_fleet.robot.traffic import TrafficView

__all__ = ["StateEncoder"]

_DUMPS = json.JSONEncoder(separators=(",", ":"), ensure_ascii=False).encode


class StateEncoder:
    """One qubot's state payloads as bytes: the constant fields encoded once, the rest
    formatted into them per tick."""

    def __init__(self, qubot_id: str, world: str | None, kinds: Sequence[str]) -> None:
        # the constant fields pass through the model once (ValidationError if they are bad)
        m.QubotState(id=qubot_id, seq=0, stamp_ns=0, cell=(0, 0), status="idle", world=world, kinds=list(kinds))
        self._head = '{"id":' + _DUMPS(qubot_id) + ',"seq":'
        self._world = ',"world":' + _DUMPS(world) + ',"goal":'
        self._kinds = ',"kinds":' + _DUMPS(list(kinds))
        self._statuses = {s: '"' + s + '"' for s in get_args(m.QubotStatus)}

    def encode(
        self,
        seq: int,
        stamp_ns: int,
        cell: Sequence[int],
        status: str,
        task_id: str | None = None,
        goal: Sequence[int] | None = None,
        rejected: Mapping[str, int] | None = None,
        decisions: Mapping[str, int] | None = None,
        moved_ns: int | None = None,
        boot_ns: int | None = None,
        traffic: TrafficView | None = None,
    ) -> bytes:
        quoted = self._statuses.get(status)
        if quoted is None:  # a programming error, not input: fail loudly
            raise ValueError(f"status {status!r} is not a QubotStatus")
        text = (
            f'{self._head}{int(seq)},"stamp_ns":{int(stamp_ns)},"cell":[{int(cell[0])},{int(cell[1])}],'
            f'"status":{quoted},"task_id":{"null" if task_id is None else _DUMPS(task_id)}'
            + self._world
            + ("null" if goal is None else f"[{int(goal[0])},{int(goal[1])}]")
            + self._kinds
            + f',"rejected":{_counts(rejected)},"decisions":{_counts(decisions)}'
            + f',"moved_ns":{_int(moved_ns)},"boot_ns":{_int(boot_ns)},"traffic":{_traffic(traffic)}}}'
        )
        return text.encode()


def _int(value: int | None) -> str:
    return "null" if value is None else str(int(value))


def _cell(cell: Sequence[int] | None) -> str:
    return "null" if cell is None else f"[{int(cell[0])},{int(cell[1])}]"


def _traffic(view: TrafficView | None) -> str:
    if view is None:
        return "null"
    granted = ",".join(_cell(c) for c in view.granted)
    return (
        f'{{"report":{int(view.report)},"granted":[{granted}],'
        f'"waiting_for":{"null" if view.waiting_for is None else _DUMPS(view.waiting_for)},'
        f'"wait_cell":{_cell(view.wait_cell)},"waited_ms":{int(view.waited_ms)}}}'
    )


def _counts(counts: Mapping[str, int] | None) -> str:
    return "{}" if not counts else _DUMPS({str(k): int(v) for k, v in counts.items()})
