"""qnet's messages: operations on qubits it holds for their holders, and its heartbeat.

Why apart from `messages.py`: the simulated quantum physical layer is one service with
its own vocabulary (handles, bases, Bell pairs); the fleet's task messages never need it.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from qubot_fleet.contract.bounds import U64
from qubot_fleet.contract.messages import Message, Nanos, now_ns
from qubot_fleet.tasks.params import Id

QubitState = Annotated[
    list[Annotated[list[float], Field(min_length=2, max_length=2)]],
    Field(min_length=2, max_length=2, description="two complex amplitudes as [re, im] pairs"),
]
Handle = Annotated[str, Field(pattern=r"^h[0-9]{1,18}\.[0-9]{1,2}$", description="a qubit held in qnet")]


class QnetOp(Message):
    """One operation on qubits held in qnet, by their holder (see quantum.network)."""

    op: Literal["pair", "prepare", "gate", "measure", "send", "fidelity", "release"]
    peer: Id | None = Field(None, description="pair: the other holder; send: the receiver")
    count: int = Field(1, ge=1, le=200_000, description="pair: how many Bell pairs")
    handles: list[Handle] = Field(default_factory=list, max_length=200_000)
    gate: str | None = Field(None, max_length=16, description="gate: h x y z s sdg t tdg rx ry rz p cx cz swap")
    params: list[float] = Field(default_factory=list, max_length=4)
    bases: list[Literal["z", "x", "y"]] | None = Field(
        None, max_length=200_000, description="measure: one per handle, or one for all"
    )
    angles: list[float] | None = Field(
        None, max_length=200_000, description="measure: angle in the X-Z plane per handle (0 = Z, pi/2 = X)"
    )
    state: QubitState | None = Field(None, description="prepare: the state")
    reference: Handle | None = Field(None, description="fidelity: the handle a prepare returned")


class QnetRequest(Message):
    """A batch of ops by one holder, applied in order (the key names the holder too)."""

    holder: Id
    session: str = Field("", max_length=128)
    ops: list[QnetOp] = Field(min_length=1, max_length=1000)


class QnetOpResult(Message):
    handles: list[str] = Field(default_factory=list)
    peer_handles: list[str] = Field(default_factory=list)
    bits: list[int] = Field(default_factory=list)
    lost: list[bool] = Field(default_factory=list)
    fidelity: float | None = None


class QnetReply(Message):
    holder: Id
    session: str = ""
    results: list[QnetOpResult] = Field(default_factory=list)
    stamp_ns: Nanos = Field(default_factory=now_ns)


class QnetState(Message):
    """qnet's heartbeat: its noise settings and what it has done so far."""

    seq: U64
    stamp_ns: Nanos
    fleet: str
    loss: float = Field(ge=0.0, le=1.0)
    depolarize: float = Field(ge=0.0, le=1.0)
    eavesdrop: list[str] | None = None
    live_qubits: int = Field(0, ge=0)
    counters: dict[str, int] = Field(default_factory=dict)
    rejected: dict[str, int] = Field(default_factory=dict)
