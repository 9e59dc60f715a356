"""Calling qnet from a process that holds a zenoh session: ops as one query per batch.

Why here: the experiment commands and the qubot node both need it, and it is the only
code that knows how a batch of `QnetOp`s travels (one `QnetRequest` on
`qnet/ops/<holder>`, answered by a `QnetReply` or an `ErrorReply`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from qubot_fleet.contract import qnet as qm
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.rpc import call

MAX_BATCH = 4000  # qubits per op in one request: keeps a payload well under 1 MiB


class QnetClient:
    """Ops on the qubits `holder` holds in qnet; raises RequestError / NoReply."""

    def __init__(self, session: Any, fleet: str, holder: str, timeout: float = 10.0) -> None:
        self.session = session
        self.keys = Keys(fleet)
        self.holder = holder
        self.timeout = timeout

    def run(self, ops: Sequence[dict[str, Any] | qm.QnetOp], session_id: str = "") -> list[qm.QnetOpResult]:
        req = qm.QnetRequest(
            holder=self.holder,
            session=session_id,
            ops=[op if isinstance(op, qm.QnetOp) else qm.QnetOp.model_validate(op) for op in ops],
        )
        reply = call(self.session, self.keys.qnet_ops(self.holder), qm.QnetReply, req, timeout=self.timeout)
        return reply.results

    def pairs(self, peer: str, count: int) -> tuple[list[str], list[str]]:
        mine: list[str] = []
        theirs: list[str] = []
        while len(mine) < count:
            n = min(MAX_BATCH, count - len(mine))
            (res,) = self.run([{"op": "pair", "peer": peer, "count": n}])
            mine += res.handles
            theirs += res.peer_handles
        return mine, theirs

    def measure(
        self, handles: Sequence[str], angles: Sequence[float] | None = None, bases: Sequence[str] | None = None
    ) -> list[int]:
        bits: list[int] = []
        for i in range(0, len(handles), MAX_BATCH):
            op: dict[str, Any] = {"op": "measure", "handles": list(handles[i : i + MAX_BATCH])}
            if angles is not None:
                op["angles"] = list(angles[i : i + MAX_BATCH]) if len(angles) > 1 else list(angles)
            if bases is not None:
                op["bases"] = list(bases[i : i + MAX_BATCH]) if len(bases) > 1 else list(bases)
            (res,) = self.run([op])
            bits += res.bits
        return bits
