"""The fast gate kernels (frame, fused blocks, projector updates) against a naive
dense-matrix reference: random states, random circuits of 1-3 qubit, controlled and
diagonal gates, n = 1..8 qubits, to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest

from qubot_fleet.quantum import gates as G
from qubot_fleet.quantum import kernels, state
from qubot_fleet.quantum.state import StateVector

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)


@pytest.fixture(params=[True, False], ids=["frame", "direct"])
def frame(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> bool:
    """Run a test with the frame on every register size (as from 13 qubits) and with none."""
    monkeypatch.setattr(state, "FRAME_MIN_QUBITS", 0 if request.param else 99)
    return bool(request.param)


def _full(gate: G.Gate, qubits: tuple[int, ...], n: int) -> np.ndarray:
    """The 2^n x 2^n matrix of ``gate`` on ``qubits``: the textbook reference, column by column."""
    local = gate.full_matrix()
    k = len(qubits)
    full = np.zeros((1 << n, 1 << n), dtype=complex)
    for col in range(1 << n):
        loc = sum(((col >> q) & 1) << (k - 1 - i) for i, q in enumerate(qubits))
        rest = col & ~sum(1 << q for q in qubits)
        for out_loc in range(1 << k):
            row = rest | sum(((out_loc >> (k - 1 - i)) & 1) << q for i, q in enumerate(qubits))
            full[row, col] += local[out_loc, loc]
    return full


def _haar(dim: int, rng: np.random.Generator) -> np.ndarray:
    z = rng.normal(size=(dim, dim)) + 1j * rng.normal(size=(dim, dim))
    q, r = np.linalg.qr(z)
    return q * (np.diag(r) / np.abs(np.diag(r)))


def _random_gate(n: int, rng: np.random.Generator) -> tuple[G.Gate, tuple[int, ...]]:
    """One gate of a random kind on random distinct qubits (controls first)."""
    one = [G.H, G.X, G.Y, G.Z, G.S, G.T, G.SDG, G.RX(rng.uniform(-3, 3)), G.RY(rng.uniform(-3, 3))]
    one += [G.RZ(rng.uniform(-3, 3)), G.PHASE(rng.uniform(-3, 3)), G.unitary_gate(_haar(2, rng))]
    kind = rng.integers(6) if n > 1 else 0
    if kind == 0:  # one-qubit (most common: exercises fusion in the frame)
        gate = one[rng.integers(len(one))]
    elif kind == 1:  # controlled one-qubit, 1..n-1 controls
        gate = G.controlled(one[rng.integers(len(one))], int(rng.integers(1, min(3, n - 1) + 1)))
    elif kind == 2:  # diagonal on 1..3 targets, maybe controlled
        t = int(rng.integers(1, min(3, n) + 1))
        diag = np.exp(1j * rng.uniform(-3, 3, size=1 << t))
        diag[rng.random(diag.size) < 0.5] = 1.0  # sparse phases: the projector-update path
        gate = G.controlled(G.unitary_gate(np.diag(diag), "diag"), int(rng.integers(0, n - t + 1)))
    elif kind == 3:  # multi-controlled Z / X, the Grover circuit's gates
        gate = G.MCZ(int(rng.integers(2, n + 1))) if rng.random() < 0.5 else G.MCX(int(rng.integers(1, n)))
    elif kind == 4:  # a dense 2- or 3-qubit unitary
        t = int(rng.integers(2, min(3, n) + 1))
        gate = G.unitary_gate(_haar(1 << t, rng))
    else:
        gate = [G.CNOT, G.CZ, G.SWAP][rng.integers(3)] if n < 3 or rng.random() < 0.5 else G.TOFFOLI
    qubits = tuple(int(q) for q in rng.permutation(n)[: gate.n_qubits])
    return gate, qubits


@pytest.mark.parametrize("n", range(1, 9))
def test_random_circuits_match_dense_matrices(n: int, frame: bool) -> None:
    rng = np.random.default_rng(1000 + n)
    for trial in range(6):
        sv = StateVector.random(n, rng)
        ref = sv.amplitudes.copy()
        for step in range(40):
            gate, qubits = _random_gate(n, rng)
            sv.apply(gate, *qubits)
            ref = _full(gate, qubits, n) @ ref
            if step % 13 == 12:  # reads mid-circuit flush the frame: check those too
                np.testing.assert_allclose(sv.amplitudes, ref, atol=1e-12, err_msg=f"trial {trial} step {step}")
        np.testing.assert_allclose(sv.amplitudes, ref, atol=1e-12, err_msg=f"trial {trial}")


@pytest.mark.parametrize("n", [3, 6, 8])
def test_phase_flip_and_measurement_through_a_frame(n: int, frame: bool) -> None:
    """A phase oracle and reads while one-qubit gates are still pending."""
    rng = np.random.default_rng(7 + n)
    sv = StateVector.random(n, rng)
    ref = sv.amplitudes.copy()
    for q in range(n):
        u = G.unitary_gate(_haar(2, rng)) if q % 3 else G.X
        sv.apply(u, q)
        ref = _full(u, (q,), n) @ ref
    marked = rng.choice(1 << n, size=2, replace=False)
    sv.phase_flip(marked)
    ref[marked] *= -1
    np.testing.assert_allclose(sv.probabilities([0, n - 1]), StateVector(n, ref).probabilities([0, n - 1]), atol=1e-12)
    many = rng.choice(1 << n, size=min(5, 1 << n), replace=False)
    sv.apply(G.H, 0)
    ref = _full(G.H, (0,), n) @ ref
    sv.phase_flip(many)
    ref[many] *= -1
    np.testing.assert_allclose(sv.amplitudes, ref, atol=1e-12)


@pytest.mark.parametrize("n,block", [(9, 4), (13, 3), (14, 4)])
def test_fused_blocks_match_gate_by_gate_beyond_one_chunk(n: int, block: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Product layers and projector updates on vectors larger than one chunk (the chunked
    loops), against the per-gate view kernel (itself checked against matrices above)."""
    monkeypatch.setattr(kernels, "CHUNK", 1 << 6)
    monkeypatch.setattr(kernels, "BLOCK_QUBITS", block)
    rng = np.random.default_rng(n)
    sv = StateVector.random(n, rng)
    flat = sv.amplitudes.copy()
    for _layer in range(3):
        us = {q: _haar(2, rng) for q in range(n) if rng.random() < 0.8}
        for q, u in us.items():
            sv.apply(G.unitary_gate(u), q)
            kernels.apply_matrix_inplace(flat, n, u, (), (q,))
        sv.apply(G.MCZ(n), *range(n))
        kernels.apply_matrix_inplace(flat, n, G.Z.matrix, tuple(range(n - 1)), (n - 1,))
        cz = tuple(int(q) for q in rng.permutation(n)[:3])
        sv.apply(G.MCZ(3), *cz)
        kernels.apply_matrix_inplace(flat, n, G.Z.matrix, cz[:2], cz[2:])
    np.testing.assert_allclose(sv.amplitudes, flat, atol=1e-12)


def test_kernel_control_values_select_the_zero_block() -> None:
    """apply_matrix_inplace with a control on |0>: X on qubit 1 where qubit 0 is 0."""
    flat = np.arange(8, dtype=complex)
    kernels.apply_matrix_inplace(flat, 3, G.X.matrix, (0,), (1,), control_values=(0,))
    np.testing.assert_array_equal(flat.real, [2, 1, 0, 3, 6, 5, 4, 7])
