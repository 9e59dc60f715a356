"""QCUs: quantum computing units, each owning its own simulated register.

Why separate registers instead of one big state vector: the paper's MQCU is "made up
of many QCUs, each QCU accomplishes some specific tasks" (Section 2), and a real
machine would keep them on separate chips.  Quantum information crosses between them
only through the QuantumBus (teleportation), never by reaching into another QCU's
amplitudes.  Each register is sized for its job: two qubits hold one of the four
actions, so the decision QCU needs no more.

The helpers at the bottom move qubits between registers the way the bus needs:
``join`` builds the joint state of two registers, ``split`` separates a joint state
back into two registers when (and only when) it is a product state, and
``drop_measured`` removes a qubit that has been measured.  They refuse, with a clear
error, anything that would silently discard entanglement.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from qubot_fleet.quantum.gates import Gate
from qubot_fleet.quantum.noise import NOISELESS, NoiseModel, gate_trajectory, idle_trajectory
from qubot_fleet.quantum.state import StateVector

__all__ = [
    "QCU",
    "ROLES",
    "MemoryQCU",
    "RegisterError",
    "drop_measured",
    "join",
    "qubits_state",
    "split",
]

ROLES = ("decision", "memory", "sensing", "communication")
_PRODUCT_TOL = 1e-9


class RegisterError(ValueError):
    """A register operation that the physics does not allow (e.g. splitting entangled qubits)."""


@dataclass
class QCU:
    """One quantum computing unit: a named register with a role and a measurement stream.

    ``rng`` is the QCU's own Generator (measurement outcomes), so runs repeat from the
    robot's seed; ``noise_rng``, spawned from it, draws the noise's Kraus jumps, so a
    noisy run and a noise-free run of one seed share their measurement stream.  ``ops``
    counts gates and preparations applied through this QCU, the unit's work for the
    report; ``noise`` acts after every gate ``apply`` makes (quantum.noise).
    """

    name: str
    role: str
    n_qubits: int
    rng: np.random.Generator
    register: StateVector = field(init=False)
    ops: int = 0
    measurements: int = 0
    noise: NoiseModel = NOISELESS
    noise_rng: np.random.Generator = field(init=False)
    # What a task kind keeps in this unit between its tasks, typed by its owner (the
    # communication QCU holds QKD's keys and sessions: robot.tasks.qkd.keys.QkdState).
    held: object | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"QCU {self.name!r}: role must be one of {ROLES}, got {self.role!r}")
        self.register = StateVector(self.n_qubits)
        self.noise_rng = self.rng.spawn(1)[0]

    def apply(self, gate: Gate, *qubits: int) -> None:
        """One gate on the register, then this QCU's noise (a trajectory step)."""
        self.register = gate_trajectory(self.register, gate, qubits, self.noise, self.noise_rng)
        self.ops += 1

    def reset(self) -> None:
        """All qubits back to |0...0>."""
        self.register = StateVector(self.n_qubits)

    def load(self, amplitudes: np.ndarray | Sequence[complex]) -> None:
        """Prepare the register in the given (normalised on load) state."""
        self.register = StateVector(self.n_qubits, np.asarray(amplitudes, dtype=np.complex128))
        self.ops += 1

    def prepare_basis(self, index: int) -> None:
        """|index>: how a classical decision enters the quantum controller."""
        self.register = StateVector.basis(self.n_qubits, int(index))
        self.ops += 1

    def measure(self, qubits: Sequence[int] | None = None) -> int:
        """Measure qubits (all by default) in Z; returns the outcome as a register index."""
        qs = list(range(self.n_qubits)) if qubits is None else list(qubits)
        bits = self.register.measure(qs, self.rng)
        self.measurements += 1
        return int(sum(int(b) << i for i, b in enumerate(bits)))

    def is_zero(self, qubits: Sequence[int]) -> bool:
        """True when every given qubit is |0> with certainty (a fresh qubit)."""
        probs = self.register.probabilities(list(qubits))
        return bool(abs(probs[0] - 1.0) < 1e-9)


class MemoryQCU:
    """The memory QCU: the stored action register of every world state.

    Why a bank and not one register: the paper stores an action register
    |a_s> = sum_a C_a |a> for every state s (Section 3.3).  Those registers never
    interact, so they are separate small registers, not one 2*S-qubit vector that no
    machine could hold.  What a learn task produced is kept as the registers'
    preparation (the learned amplitudes); ``prepare(s)`` makes a fresh copy of |a_s>
    each time the robot acts in s, because the bus consumes what it moves (no cloning).
    The copy is stored for ``noise.memory_time`` before the bus takes it, and relaxes
    meanwhile (T1/T2: quantum.noise.idle_trajectory).
    """

    role = "memory"

    def __init__(
        self, name: str, n_states: int, n_qubits: int, rng: np.random.Generator, noise: NoiseModel = NOISELESS
    ) -> None:
        self.name = name
        self.n_states = int(n_states)
        self.n_qubits = int(n_qubits)
        self.rng = rng
        self.noise = noise
        self.noise_rng = rng.spawn(1)[0]
        dim = 1 << self.n_qubits
        self._amplitudes = np.full((self.n_states, dim), 1.0 / math.sqrt(dim), dtype=np.complex128)
        self.stored = 0
        self.ops = 0
        self.measurements = 0

    def store(self, amplitudes: np.ndarray) -> None:
        """Store (S, A) amplitudes, A <= 2^n_qubits (padded with zero amplitude)."""
        amps = np.asarray(amplitudes, dtype=np.complex128)
        dim = 1 << self.n_qubits
        if amps.ndim != 2 or amps.shape[0] != self.n_states or amps.shape[1] > dim:
            raise ValueError(f"memory {self.name}: amplitudes must be ({self.n_states}, <= {dim}), got {amps.shape}")
        norms = np.linalg.norm(amps, axis=1)
        if not np.all(np.isfinite(norms)) or np.any(norms == 0):
            raise ValueError(f"memory {self.name}: every state's amplitudes must be finite and nonzero")
        self._amplitudes = np.zeros((self.n_states, dim), dtype=np.complex128)
        self._amplitudes[:, : amps.shape[1]] = amps / norms[:, None]
        self.stored = self.n_states

    def prepare(self, state: int) -> StateVector:
        """A fresh register holding |a_state> (uniform until a learn task stored one)."""
        if not 0 <= int(state) < self.n_states:
            raise ValueError(f"memory {self.name}: state {state} out of range 0..{self.n_states - 1}")
        self.ops += 1
        register = StateVector(self.n_qubits, self._amplitudes[int(state)])
        return idle_trajectory(register, self.noise.memory_time, self.noise, self.noise_rng)

    def probabilities(self, state: int) -> np.ndarray:
        return np.abs(self._amplitudes[int(state)]) ** 2


# -- register algebra the bus and the controller use ----------------------------------


def join(high: StateVector, low: StateVector) -> StateVector:
    """The joint state high (x) low; ``low``'s qubits become qubits 0..m-1."""
    return high.tensor(low)


def split(joint: StateVector, n_low: int) -> tuple[StateVector, StateVector]:
    """Undo ``join``: (high, low) registers, if the joint state is a product across the cut.

    Raises RegisterError when the two parts are entangled (Schmidt rank > 1): splitting
    would throw the correlation away, which no physical operation does.
    """
    n_high = joint.n_qubits - n_low
    mat = np.asarray(joint.amplitudes).reshape(1 << n_high, 1 << n_low)
    u, s, vh = np.linalg.svd(mat, full_matrices=False)
    if s.size > 1 and float(np.sum(s[1:] ** 2)) > _PRODUCT_TOL:
        raise RegisterError(
            f"cannot split a {joint.n_qubits}-qubit state into {n_high} + {n_low} qubits: "
            f"the parts are entangled (Schmidt weight {float(np.sum(s[1:] ** 2)):.3g} beyond the first)"
        )
    return StateVector(n_high, u[:, 0] * s[0]), StateVector(n_low, vh[0])


def drop_measured(state: StateVector, qubit: int, bit: int) -> StateVector:
    """Remove a qubit already collapsed to ``bit``; the rest keeps its amplitudes."""
    n = state.n_qubits
    tensor = np.asarray(state.amplitudes).reshape((2,) * n)
    axis = n - 1 - qubit
    rest = np.take(tensor, bit, axis=axis)
    if float(np.sum(np.abs(rest) ** 2)) < 1 - 1e-9:
        raise RegisterError(f"qubit {qubit} is not collapsed to {bit}; measure it before dropping it")
    return StateVector(n - 1, rest.reshape(-1))


def qubits_state(state: StateVector, qubits: Sequence[int]) -> np.ndarray:
    """The pure state of ``qubits`` (little-endian over that list) if they are a product
    with the rest of the register; RegisterError otherwise.  The global phase is arbitrary.
    """
    qs = list(qubits)
    n = state.n_qubits
    tensor = np.asarray(state.amplitudes).reshape((2,) * n)
    axes = [n - 1 - q for q in reversed(qs)]  # qubits[-1] is the most significant
    rest = [a for a in range(n) if a not in axes]
    mat = np.transpose(tensor, axes + rest).reshape(1 << len(qs), -1)
    u, s, _ = np.linalg.svd(mat, full_matrices=False)
    if s.size > 1 and float(np.sum(s[1:] ** 2)) > _PRODUCT_TOL:
        raise RegisterError(f"qubits {qs} are entangled with the rest of their register")
    return u[:, 0]
