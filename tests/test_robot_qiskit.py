"""The Qiskit backend: the same decision rounds sampled on qiskit-aer agree with the numpy path.

Chi-square test of homogeneity (2 x K table of readings, K outcomes) per round circuit and
per decision histogram, each at level 0.01 / (number of tables) (Bonferroni): the whole
test wrongly fails with probability at most 0.01 when both paths sample one distribution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from qubot_fleet.quantum.noise import NOISELESS, NoiseModel, parse_noise
from qubot_fleet.quantum.qiskit_backend import qiskit_available
from qubot_fleet.quantum.search import Round
from qubot_fleet.quantum.state import StateVector
from qubot_fleet.robot.controller import Actuator, QuantumController
from qubot_fleet.robot.decision import DecisionQCU, make_backend, round_ops

REASON = qiskit_available()
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or "")
ALPHA = 0.01


def chi2_sf(x: float, df: int) -> float:
    """P(chi^2_df > x), closed forms for integer df (no scipy needed)."""
    if df % 2 == 0:
        term, total = 1.0, 1.0
        for i in range(1, df // 2):
            term *= (x / 2) / i
            total += term
        return math.exp(-x / 2) * total
    total = math.erfc(math.sqrt(x / 2))
    term = math.sqrt(2 * x / math.pi) * math.exp(-x / 2)
    for i in range(1, (df + 1) // 2):
        total += term
        term *= x / (2 * i + 1)
    return total


def homogeneity_p(a: np.ndarray, b: np.ndarray) -> float:
    """p-value of the chi-square test that two histograms come from one distribution."""
    keep = (a + b) > 0
    table = np.stack([a[keep], b[keep]]).astype(float)
    if table.shape[1] < 2:
        return 1.0
    expected = table.sum(1, keepdims=True) * table.sum(0, keepdims=True) / table.sum()
    stat = float(((table - expected) ** 2 / expected).sum())
    return chi2_sf(stat, table.shape[1] - 1)


def test_chi2_sf_closed_forms() -> None:
    assert chi2_sf(3.841458820694124, 1) == pytest.approx(0.05, abs=1e-9)
    assert chi2_sf(5.991464547107979, 2) == pytest.approx(0.05, abs=1e-9)
    assert chi2_sf(7.814727903251178, 3) == pytest.approx(0.05, abs=1e-9)
    assert chi2_sf(14.067140449340169, 7) == pytest.approx(0.05, abs=1e-9)


def numpy_counts(dec: DecisionQCU, ctl: QuantumController, rnd: Round, shots: int) -> np.ndarray:
    """The numpy path's readings of one round: register, noisy gates, CNOTs, actuator."""
    out = np.zeros(1 << dec.n_qubits, dtype=np.int64)
    ops = round_ops(dec.n_qubits, rnd.marked, rnd.iterations)
    for _ in range(shots):
        out[dec.run_round(ops, ctl)] += 1
    return out


def qiskit_counts(
    sampler: object, dec: DecisionQCU, ctl: QuantumController, rnd: Round, noise: NoiseModel, shots: int
) -> np.ndarray:
    """Qiskit-aer's readings of the same round: the register's gates, then the controller's CNOTs
    (the sampler draws a fresh simulator seed per call from its Generator)."""
    ops = [(g, tuple(q + dec.n_qubits for q in qs)) for g, qs in round_ops(dec.n_qubits, rnd.marked, rnd.iterations)]
    return sampler.counts(ops + ctl.cnot_ops(), 2 * dec.n_qubits, list(range(dec.n_qubits)), noise, shots)  # type: ignore[union-attr]


@pytest.mark.parametrize("n_actions", [4, 8])
def test_noiseless_round_readings_agree_with_the_numpy_path(n_actions: int) -> None:
    """The rounds of real decisions that have an oracle and at least one iterate (a round
    without either reads out uniformly whatever the circuit does, and tests nothing)."""
    dec = DecisionQCU(n_actions, np.random.default_rng(1))
    ctl = QuantumController(dec, Actuator(dec.n_qubits, np.random.default_rng(2)))
    rounds: dict[tuple[tuple[int, ...], int], Round] = {}

    def keep(rnd: Round, _reg: StateVector) -> None:
        if len(rnd.marked) and rnd.iterations:
            rounds.setdefault((tuple(int(k) for k in rnd.marked), rnd.iterations), rnd)

    costs = np.array([3.0, 1.0, 4.0, 2.0, 6.0, 5.0, 8.0, 7.0][:n_actions])
    for _ in range(6):  # the rounds of real decisions
        dec.decide(costs, ctl, on_round=keep)
    chosen = sorted(rounds.values(), key=lambda r: -r.iterations)[:4]
    assert chosen, "no informative round in six decisions"
    shots = 800
    sampler = make_backend("qiskit", np.random.default_rng(3))
    for rnd in chosen:
        q = qiskit_counts(sampler, dec, ctl, rnd, NOISELESS, shots)
        n = numpy_counts(dec, ctl, rnd, shots)
        assert homogeneity_p(q, n) > ALPHA / len(chosen), (rnd, q, n)


NOISE = "depolarizing=0.05,t1=1e-6,t2=0.8e-6"


def test_noisy_round_readings_agree_with_the_numpy_path() -> None:
    """Two rounds chosen for power: one marked action of 4 and one Grover iterate, which
    reads out that action with certainty without noise, so the readout is where the noise
    shows (P(marked) 0.33 with this noise model instead of 1).

    Power, computed before the test was written: against a Qiskit path that dropped the
    depolarizing channel (T1 and T2 kept; P(marked) 0.42 and 0.45), with 1500 shots per
    path and per round, the test rejects with probability 0.9995 (Monte Carlo over 2000
    repetitions, both distributions estimated from 5000 numpy trajectories each; 0.97 at
    1000 shots); against a noiseless Qiskit path, 1 to many digits. Its size: it wrongly
    fails with probability at most 0.01 (Bonferroni over the two rounds; 0.015 measured)."""
    noise = parse_noise(NOISE)
    dec = DecisionQCU(4, np.random.default_rng(1), noise=noise)
    ctl = QuantumController(dec, Actuator(dec.n_qubits, np.random.default_rng(2)))
    rounds = [Round(threshold=0, marked=np.array([m]), iterations=1) for m in (1, 2)]
    shots = 1500
    sampler = make_backend("qiskit", np.random.default_rng(3))
    for rnd in rounds:
        q = qiskit_counts(sampler, dec, ctl, rnd, noise, shots)
        n = numpy_counts(dec, ctl, rnd, shots)
        target = int(rnd.marked[0])
        assert n[target] < 0.6 * shots, n  # the noise is there to be tested (noiseless: all shots)
        assert homogeneity_p(q, n) > ALPHA / len(rounds), (rnd, q, n)


def test_whole_decisions_agree_with_the_numpy_path() -> None:
    """The same decisions (costs, lean budget so the outcome is random) on both backends."""
    costs = [3.0, 1.0, 4.0, 2.0]
    hist = {}
    for name in ("numpy", "qiskit"):
        dec = DecisionQCU(
            4,
            np.random.default_rng(4),
            noise=NOISELESS,
            max_queries=3,
            backend=make_backend(name, np.random.default_rng(5)),
        )
        ctl = QuantumController(dec, Actuator(2, np.random.default_rng(6)))
        h = np.zeros(4, dtype=np.int64)
        for _ in range(400):
            h[dec.decide(costs, ctl).action] += 1
        hist[name] = h
        assert dec.gates > 0 and dec.round_measurements > 400
    assert hist["numpy"][0] + hist["numpy"][2] + hist["numpy"][3] > 40  # a lean budget errs: not a trivial test
    assert homogeneity_p(hist["numpy"], hist["qiskit"]) > ALPHA
