"""The decision QCU: Durr-Hoyer minimum finding run on its own action register.

Two ways to decide, both from the paper:

* Planning (Section 3.2): at a state, finding the best action is an unstructured search
  over action costs, cost(a) = one step + cost-to-go of the cell it leads to.  The QCU
  runs Durr-Hoyer minimum finding on its register, round by round
  (``quantum.search.DurrHoyerRounds`` holds the rules):

      round 0:  H on every qubit; the controller CNOTs the register onto the actuator,
                the actuator measures: a uniformly random first threshold y
                (an index >= N, a padding state, is drawn again);
      round r:  reset, H on every qubit, j Grover iterates whose phase oracle marks
                T[i] < T[y] (compiled into X / multi-controlled-Z gates on the
                register: ``round_ops``), the controller's CNOTs, the actuator's
                measurement x; the classical check T[x] < T[y] (one query) moves y.

  The actuator's reading of each round is that round's outcome, so what the motor
  finally executes is the last reading that improved y: a value the register produced,
  never one copied in.  Gates, measurements and oracle queries (iterates + checks) are
  counted per decision.  Alongside, the classical argmin of the same costs is computed
  as a check only (it never steers the decision): ``Decision.optimal`` and the QCU's
  ``differed`` count say how often noise made the robot pick a worse action.
* A learned QRL policy (Section 3.3): the stored action register
  |a_s> = sum_a C_a |a> is moved into the decision register (over the quantum bus) and
  left in superposition; the action collapses only when the actuator measures.

Noise (``quantum.noise``) acts on every gate applied here and on the controller's
CNOTs.  With ``backend`` set (robot.backends), each round's whole circuit, controller
and measurement included, is sampled there instead (e.g. qiskit-aer), and the registers
are left in the basis state that was read.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np

from qubot_fleet.quantum.circuits import Circuit, grover_iterate
from qubot_fleet.quantum.gates import Gate, H
from qubot_fleet.quantum.noise import NOISELESS, NoiseModel
from qubot_fleet.quantum.search import DurrHoyerRounds, Round
from qubot_fleet.quantum.state import StateVector
from qubot_fleet.robot.controller import QuantumController
from qubot_fleet.robot.qcu import QCU

__all__ = ["BACKENDS", "UNREACHABLE_COST", "Decision", "DecisionQCU", "RoundBackend", "make_backend", "round_ops"]

# Durr-Hoyer needs finite values: an action whose cell cannot reach the goal costs this
# much more than any real route could (routes are shorter than the number of cells).
UNREACHABLE_COST = 1e9


@dataclass(frozen=True)
class Decision:
    """One planning decision: the chosen action, its cost, and what finding it cost.

    optimal: whether the action's cost equals the classical minimum (a check computed
    beside the decision, never used to make it).
    """

    action: int
    cost: float
    oracle_queries: int
    rounds: int
    gates: int = 0
    measurements: int = 0
    optimal: bool = True


class RoundBackend(Protocol):
    """Something that samples a round's circuit once: joint register, actuator = qubits 0..n-1."""

    name: str

    def sample(self, ops: Circuit, n_qubits: int, measured: list[int], noise: NoiseModel) -> int: ...


def round_ops(n_qubits: int, marked: np.ndarray | list[int], iterations: int) -> Circuit:
    """H on every qubit, then ``iterations`` x (phase oracle on ``marked``, diffusion).

    The same gates `quantum qasm grover` prints; an empty ``marked`` (y is already the
    minimum) makes the oracle the identity, so only the diffusions remain.
    """
    return list(_round_ops(int(n_qubits), tuple(sorted(int(k) for k in marked)), int(iterations)))


@lru_cache(maxsize=4096)
def _round_ops(n_qubits: int, marked: tuple[int, ...], iterations: int) -> tuple[tuple[Gate, tuple[int, ...]], ...]:
    """The circuit of a round, built once per (register, marked set, iterations): gates
    are immutable values, and a qubot asks for the same few rounds at every move."""
    ops: Circuit = [(H, (q,)) for q in range(n_qubits)]
    step = grover_iterate(n_qubits, list(marked))
    for _ in range(iterations):
        ops += step
    return tuple(ops)


@lru_cache(maxsize=4096)
def _round_output(n_qubits: int, marked: tuple[int, ...], iterations: int) -> np.ndarray:
    """What a noiseless round leaves on the register: its circuit applied gate by gate to
    |0...0>, once. Without noise the round is a pure function of (register, marked set,
    iterations), and Durr-Hoyer asks for the same few rounds at every move; with noise
    each run is its own trajectory and every gate runs every time."""
    register = StateVector(n_qubits)
    for gate, qubits in _round_ops(n_qubits, marked, iterations):
        register.apply(gate, *qubits)
    out = register.amplitudes.copy()
    out.flags.writeable = False
    return out


class DecisionQCU(QCU):
    """The action register, the search that runs on it, and its counters."""

    def __init__(
        self,
        n_actions: int,
        rng: np.random.Generator,
        name: str = "decision",
        noise: NoiseModel = NOISELESS,
        max_queries: int | None = None,
        backend: RoundBackend | None = None,
        reuse_rounds: bool = True,
    ) -> None:
        n_qubits = max(1, (int(n_actions) - 1).bit_length())
        super().__init__(name=name, role="decision", n_qubits=n_qubits, rng=rng, noise=noise)
        self.n_actions = int(n_actions)
        self.max_queries = max_queries
        self.backend = backend
        self.reuse_rounds = reuse_rounds  # False: every round's gates run even without noise (bench decision)
        self.oracle_queries = 0
        self.decisions = 0
        self.gates = 0
        self.round_measurements = 0
        self.differed = 0

    def decide(
        self,
        costs: np.ndarray,
        controller: QuantumController,
        on_round: Callable[[Round, StateVector], None] | None = None,
    ) -> Decision:
        """Durr-Hoyer over ``costs`` (one per action) on this register; see the module doc.

        ``on_round(round, register)`` sees the register after each round's iterates,
        before the controller copies it (tests compare it with a hand computation).
        """
        c = np.asarray(costs, dtype=np.float64).reshape(-1)
        if c.size != self.n_actions:
            raise ValueError(f"decision needs {self.n_actions} action costs, got {c.size}")
        c = np.where(np.isfinite(c), c, UNREACHABLE_COST)
        if controller.decision is not self:
            raise ValueError("decide: the controller must be wired to this decision QCU")
        gates0, measured0 = self.gates, self.round_measurements
        machine = DurrHoyerRounds(c, max_queries=self.max_queries)
        y = self.n_actions
        while y >= self.n_actions:  # round 0: a uniformly random first threshold
            y = self.run_round(round_ops(self.n_qubits, [], 0), controller, output=self._output((), 0))
        machine.start(y)
        while (rnd := machine.next_round(self.rng)) is not None:
            ops = round_ops(self.n_qubits, rnd.marked, rnd.iterations)
            output = self._output(tuple(sorted(int(k) for k in rnd.marked)), rnd.iterations)
            machine.record(self.run_round(ops, controller, rnd, on_round, output))
        res = machine.result()
        optimal = bool(c[res.index] <= c.min())
        self.oracle_queries += res.oracle_queries
        self.decisions += 1
        self.differed += 0 if optimal else 1
        return Decision(
            int(res.index),
            float(res.value),
            int(res.oracle_queries),
            int(res.rounds),
            self.gates - gates0,
            self.round_measurements - measured0,
            optimal,
        )

    def _output(self, marked: tuple[int, ...], iterations: int) -> np.ndarray | None:
        """The round's register after its gates, when that is the same every time (no noise)."""
        if self.backend is not None or not self.reuse_rounds or not self.noise.is_noiseless:
            return None
        return _round_output(self.n_qubits, marked, iterations)

    def run_round(
        self,
        ops: Circuit,
        controller: QuantumController,
        rnd: Round | None = None,
        on_round: Callable[[Round, StateVector], None] | None = None,
        output: np.ndarray | None = None,
    ) -> int:
        """One round: its gates on the register, the controller's CNOTs, the actuator's reading.

        ``output``, when given, is what ``ops`` leave on |0...0> without noise
        (``_round_output``): the register is set to it instead of running the gates again."""
        n = self.n_qubits
        self.gates += len(ops) + n  # the round's gates and the controller's n CNOTs
        self.round_measurements += 1
        if self.backend is not None:
            joint = [(g, tuple(q + n for q in qs)) for g, qs in ops] + controller.cnot_ops()
            outcome = self.backend.sample(joint, 2 * n, list(range(n)), self.noise)
            controller.record_remote(outcome)
            return outcome
        if output is not None:
            self.register = StateVector(n, output)
            self.ops += len(ops)
        else:
            self.reset()
            for gate, qubits in ops:
                self.apply(gate, *qubits)
        if on_round is not None and rnd is not None:
            on_round(rnd, self.register)
        return controller.drive()

    def stats(self) -> dict[str, int]:
        """The counters a qubot reports (QubotState.decisions)."""
        return {
            "decisions": self.decisions,
            "oracle_queries": self.oracle_queries,
            "gates": self.gates,
            "measurements": self.round_measurements,
            "differed": self.differed,
        }


BACKENDS = ("numpy", "qiskit")


def make_backend(name: str, rng: np.random.Generator) -> RoundBackend | None:
    """The round backend called ``name``: None runs rounds on the QCU's own register."""
    if name == "numpy":
        return None
    if name == "qiskit":
        from qubot_fleet.quantum.qiskit_backend import QiskitSampler

        return QiskitSampler(rng)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {name!r}")
