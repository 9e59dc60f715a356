"""What qnet holds: joint systems by number, qubits by handle, its counters, its refusals.

Why apart from `network.py`: these are the records and limits the network's operations
share; the operations themselves (pair, gate, measure, send) are the network's.
"""

from __future__ import annotations

from dataclasses import dataclass

from qubot_fleet.quantum import gates as g
from qubot_fleet.quantum.density import DensityMatrix

MAX_SYSTEM_QUBITS = 6  # a joint system above this is refused: protocols need 2-3 qubits
DEFAULT_QUOTA = 200_000  # live qubits one holder may keep

ONE_QUBIT = {"h": g.H, "x": g.X, "y": g.Y, "z": g.Z, "s": g.S, "sdg": g.SDG, "t": g.T, "tdg": g.TDG, "id": g.I}
ROTATIONS = {"rx": g.RX, "ry": g.RY, "rz": g.RZ, "p": g.PHASE}
TWO_QUBIT = {"cx": g.CNOT, "cnot": g.CNOT, "cz": g.CZ, "swap": g.SWAP}
LOCAL_GATES: tuple[str, ...] = tuple(sorted({*ONE_QUBIT, *ROTATIONS, *TWO_QUBIT}))


class QnetError(ValueError):
    """A request qnet refuses; `reason` is a short tag for the error reply and counters."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass
class HeldSystem:
    """A joint density matrix; `handles[q]` names qubit q of it."""

    rho: DensityMatrix
    handles: list[str]


@dataclass
class HeldQubit:
    owner: str
    system: int


@dataclass
class Counters:
    transmitted: int = 0
    lost: int = 0
    depolarized: int = 0
    intercepted: int = 0
    pairs: int = 0
    measured: int = 0
    gates: int = 0
    refused: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)
