"""One Grover iteration timed on every path, in one run: `qubot-fleet bench grover`.

The yardstick is a numpy copy of the same complex128 vector (memory bandwidth), so
the ratios mean the same thing on any machine: the dense path should be within 1.5x
of two copies. qiskit-aer and qulacs run the gate-level circuit (H, X, multi-
controlled Z, as `quantum qasm grover` prints it) when they are importable; so does
our own strided-view simulator, for a gate-level vs gate-level comparison.
"""

from __future__ import annotations

import importlib.util
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from qubot_fleet.progress import Progress, status_line
from qubot_fleet.quantum.circuits import grover_iterate, simulate
from qubot_fleet.quantum.exact import DenseGrover, SubspaceGrover
from qubot_fleet.quantum.state import StateVector

EXTERNAL = (("qiskit-aer", "qiskit_aer"), ("qulacs", "qulacs"))
HEADERS = (
    "qubits",
    "copy ms",
    "dense ms",
    "dense/2copies",
    "subspace us",
    "gate-level ms",
    "aer ms",
    "qulacs ms",
    "aer/dense",
    "qulacs/dense",
    "aer/gate-level",
)


@dataclass(frozen=True)
class GroverTiming:
    """Seconds per iteration on each path for one register size (None: not run)."""

    qubits: int
    copy: float
    dense: float
    subspace: float
    gate_level: float | None
    aer: float | None
    qulacs: float | None


def memory_needed(qubits: Sequence[int]) -> tuple[int, int | None]:
    """Bytes the largest register needs (copy source, copy target, dense vector) and the
    bytes free now (None when the system does not say)."""
    try:
        free: int | None = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        free = None
    return 3 * 16 * (1 << max(qubits)), free


def missing_external() -> list[str]:
    """The external simulators that are not installed."""
    return [name for name, module in EXTERNAL if importlib.util.find_spec(module) is None]


def _best(fn: Callable[[], object], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def time_size(
    n: int, repeats: int, gate_level_max: int, external: bool, progress: Progress | None = None
) -> GroverTiming:
    """Every path on an n-qubit register; the marked state is fixed, so runs compare."""
    say = status_line(progress)
    dim = 1 << n
    marked = dim - 1 - 0b1010 if n >= 4 else 0
    reps = repeats if n <= 22 else max(2, repeats // 2)
    say(f"{n} qubits ({dim * 16 / 2**20:.0f} MiB): numpy copy and dense path ...")
    src = np.full(dim, 1 / math.sqrt(dim), dtype=np.complex128)
    dst = np.empty_like(src)
    dense = DenseGrover(dim, [marked])
    # interleaved, best of many: both see the same machine load, and the minimum
    # drops the runs another process preempted
    t_copy = t_dense = math.inf
    for _ in range(max(reps, min(50, (1 << 22) // dim))):
        t_copy = min(t_copy, _best(lambda: np.copyto(dst, src), 1))
        t_dense = min(t_dense, _best(lambda: dense.iterate(1), 1))
    sub = SubspaceGrover(dim, [marked])

    def thousand() -> None:
        for _ in range(1000):
            sub.iterate(1)

    t_sub = _best(thousand, reps) / 1000
    t_gate = None
    if n <= gate_level_max:
        say(f"{n} qubits: gate-level (ours) ...")
        ops = grover_iterate(n, [marked])
        sv = StateVector(n)
        t_gate = _best(lambda: simulate(ops, n, sv), max(1, reps // 2))
    t_aer = t_qulacs = None
    if external:
        say(f"{n} qubits: qiskit-aer ...")
        t_aer = _aer_per_iteration(n, marked)
        say(f"{n} qubits: qulacs ...")
        t_qulacs = _qulacs_per_iteration(n, marked, max(1, reps // 2))
    return GroverTiming(n, t_copy, t_dense, t_sub, t_gate, t_aer, t_qulacs)


def time_grover(
    qubits: Sequence[int],
    repeats: int,
    gate_level_max: int,
    external: bool,
    progress: Progress | None = None,
) -> list[GroverTiming]:
    """`time_size` for each register size, one after the other (each frees its vectors
    before the next allocates)."""
    return [time_size(n, repeats, gate_level_max, external, progress) for n in qubits]


def rows(timings: Sequence[GroverTiming]) -> list[list[str]]:
    """A row per size under HEADERS: milliseconds, microseconds, ratios ('-': not run)."""

    def ms(t: float | None) -> str:
        return "-" if t is None else f"{t * 1e3:.3f}" if t < 1e-2 else f"{t * 1e3:.1f}"

    def ratio(a: float | None, b: float | None) -> str:
        return "-" if a is None or b is None else f"{a / b:.2f}" if a / b < 100 else f"{a / b:.0f}"

    return [
        [
            str(t.qubits),
            ms(t.copy),
            ms(t.dense),
            ratio(t.dense, 2 * t.copy),
            f"{t.subspace * 1e6:.2f}",
            ms(t.gate_level),
            ms(t.aer),
            ms(t.qulacs),
            ratio(t.aer, t.dense),
            ratio(t.qulacs, t.dense),
            ratio(t.aer, t.gate_level),
        ]
        for t in timings
    ]


def _aer_per_iteration(n: int, marked: int) -> float | None:
    try:
        from qiskit import QuantumCircuit, transpile
        from qiskit.circuit.library import ZGate
        from qiskit_aer import AerSimulator
    except ImportError:
        return None
    import logging

    logging.getLogger("qiskit").setLevel(logging.WARNING)  # its transpiler logs every pass at INFO
    sim = AerSimulator(method="statevector")
    flips = [q for q in range(n) if not (marked >> q) & 1]

    def circuit(j: int) -> QuantumCircuit:
        qc = QuantumCircuit(n)
        qc.h(range(n))
        mcz = ZGate().control(n - 1) if n > 1 else ZGate()
        for _ in range(j):
            if flips:
                qc.x(flips)
            qc.append(mcz, range(n))
            if flips:
                qc.x(flips)
            qc.h(range(n))
            qc.x(range(n))
            qc.append(mcz, range(n))
            qc.x(range(n))
            qc.h(range(n))
        qc.save_statevector()
        return qc

    def run_once(tqc: QuantumCircuit) -> None:
        sim.run(tqc).result()

    run_once(transpile(circuit(1), sim))  # warm-up: library and thread-pool start
    # t(1 + extra) - t(1) cancels set-up, the H layer and the state read-out; enough
    # extra iterations that the difference is well above timer and scheduling noise
    extra = max(1, min(64, 1 << max(0, 22 - n)))
    circuits = [transpile(circuit(j), sim) for j in (1, 1 + extra)]
    for _ in range(3):  # under heavy machine load the difference can come out <= 0: measure again
        times = [_best(partial(run_once, tqc), 2) for tqc in circuits]
        if times[1] - times[0] > 0.05 * times[0]:
            return (times[1] - times[0]) / extra
    return None  # reported as '-': too noisy to separate one iteration from the set-up


def _qulacs_per_iteration(n: int, marked: int, repeats: int) -> float | None:
    try:
        from qulacs import QuantumCircuit, QuantumState
        from qulacs.gate import Z, to_matrix_gate
    except ImportError:
        return None

    def mcz() -> Any:
        g = to_matrix_gate(Z(n - 1))
        for c in range(n - 1):
            g.add_control_qubit(c, 1)
        return g

    flips = [q for q in range(n) if not (marked >> q) & 1]
    circ = QuantumCircuit(n)
    for q in flips:
        circ.add_X_gate(q)
    circ.add_gate(mcz())
    for q in flips:
        circ.add_X_gate(q)
    for layer in ("H", "X"):
        for q in range(n):
            getattr(circ, f"add_{layer}_gate")(q)
    circ.add_gate(mcz())
    for layer in ("X", "H"):
        for q in range(n):
            getattr(circ, f"add_{layer}_gate")(q)
    state = QuantumState(n)
    state.set_zero_state()
    circ.update_quantum_state(state)  # warm-up
    return _best(lambda: circ.update_quantum_state(state), repeats)
