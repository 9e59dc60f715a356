"""The decision made on the decision QCU's register: each round against a hand computation,
the actuator's readings as the rounds' outcomes, and noisy decisions at the predicted rate."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from qubot_fleet.quantum.noise import NOISELESS, parse_noise
from qubot_fleet.quantum.search import Round
from qubot_fleet.quantum.state import StateVector
from qubot_fleet.robot.controller import Actuator, QuantumController
from qubot_fleet.robot.decision import DecisionQCU, round_ops
from qubot_fleet.robot.decision_model import predicted_differ_rate

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)


def hand(n_qubits: int, marked: list[int], j: int) -> np.ndarray:
    """The paper's eqs. (9)-(12) by hand: start uniform; j times flip the marked signs
    (U_k) and invert about the mean (U_s: a_i -> 2<a> - a_i)."""
    a = np.full(1 << n_qubits, 1 / math.sqrt(1 << n_qubits))
    for _ in range(j):
        a[marked] *= -1
        a = 2 * a.mean() - a
    return a


def wired(n_actions: int, seed: int, **kw: object) -> tuple[DecisionQCU, QuantumController]:
    dec = DecisionQCU(n_actions, np.random.default_rng(seed), **kw)  # type: ignore[arg-type]
    return dec, QuantumController(dec, Actuator(dec.n_qubits, np.random.default_rng(seed + 1)))


def test_hand_computation_spot_values() -> None:
    s = 1 / math.sqrt(8)
    assert np.allclose(hand(2, [1], 1), [0, 1, 0, 0])  # 4 actions, one marked: certain after 1
    assert np.allclose(hand(2, [0, 1, 3], 1), [0, 0, -1, 0])  # three marked: the unmarked one!
    assert np.allclose(np.abs(hand(2, [0, 2], 1)), 0.5)  # two of four: back to uniform magnitudes
    assert hand(3, [5], 1)[5] == pytest.approx(2.5 * s)  # sin(3 theta), sin^2 theta = 1/8
    assert hand(3, [5], 1)[0] == pytest.approx(0.5 * s)
    assert hand(3, [5], 2)[5] == pytest.approx(2.75 * s)  # sin(5 theta) = 0.9723


@pytest.mark.parametrize("n_actions", [4, 8])
def test_register_after_each_round_matches_the_hand_computation(n_actions: int) -> None:
    rng = np.random.default_rng(n_actions)
    dec, ctl = wired(n_actions, seed=20 + n_actions)
    seen: set[tuple[int, int]] = set()
    checked = 0

    def check(rnd: Round, register: StateVector) -> None:
        nonlocal checked
        want = hand(dec.n_qubits, list(rnd.marked), rnd.iterations)
        got = np.asarray(register.amplitudes)
        # the circuit's diffusion is I - 2|s><s| = -(2|s><s| - I): equal up to (-1)^j
        assert np.allclose(got, (-1) ** rnd.iterations * want, atol=1e-12)
        seen.add((len(rnd.marked), rnd.iterations))
        checked += 1

    for _ in range(40):
        costs = rng.permutation(np.arange(1.0, n_actions + 1))
        d = dec.decide(costs, ctl, on_round=check)
        assert d.action == int(np.argmin(costs)) and d.optimal
    assert checked == dec.round_measurements - 40  # every round but round 0 (no iterates)
    assert {(0, 0), (0, 1), (1, 1)} <= seen  # oracles with and without marks, j = 0 and j >= 1
    if n_actions == 8:
        assert any(j == 2 for _, j in seen)  # m grows past 2 on 3 qubits


def test_each_rounds_threshold_is_the_last_improving_actuator_reading() -> None:
    dec, ctl = wired(8, seed=5)
    costs = np.array([5.0, 3.0, 7.0, 1.0, 6.0, 2.0, 8.0, 4.0])
    readings: list[int] = []
    thresholds: list[int] = []
    drive = ctl.drive

    def spy() -> int:
        readings.append(drive())
        return readings[-1]

    ctl.drive = spy  # type: ignore[method-assign]
    for _ in range(20):
        readings.clear(), thresholds.clear()
        d = dec.decide(costs, ctl, on_round=lambda rnd, _reg: thresholds.append(rnd.threshold))
        y = readings[0]  # round 0's reading is the first threshold
        for k, threshold in enumerate(thresholds):
            assert threshold == y
            x = readings[k + 1]
            if costs[x] < costs[y]:
                y = x
        assert d.action == y  # what the motor executes is a reading the actuator made
    assert ctl.actuator.measurements == dec.round_measurements


def test_a_round_is_the_circuit_quantum_qasm_exports() -> None:
    from qubot_fleet.quantum.circuits import grover_circuit

    ops, _ = grover_circuit(3, [2, 5], 2)
    assert round_ops(3, [2, 5], 2) == ops


@pytest.mark.parametrize(
    ("n_actions", "budget", "spec", "trials"),
    [(4, 4, "depolarizing=0.2,t1=2e-6,t2=1e-6", 1000), (8, 6, "depolarizing=0.1", 600)],
)
def test_noisy_decisions_differ_from_the_argmin_at_the_predicted_rate(
    n_actions: int, budget: int, spec: str, trials: int
) -> None:
    """Prediction: the exact density-matrix model (robot.decision_model), not trajectories.
    Bound: |measured - predicted| < 4 binomial standard deviations (two-sided p ~ 6e-5)."""
    noise = parse_noise(spec)
    costs = np.array([3.0, 1.0, 4.0, 2.0, 6.0, 5.0, 8.0, 7.0][:n_actions])
    predicted = predicted_differ_rate(costs, noise, budget)
    clean = predicted_differ_rate(costs, NOISELESS, budget)
    sd = math.sqrt(predicted * (1 - predicted) / trials)
    assert predicted - clean > 4 * sd  # the noise moves the rate by more than the test's bound
    dec, ctl = wired(n_actions, seed=99, noise=noise, max_queries=budget)
    for _ in range(trials):
        dec.decide(costs, ctl)
    measured = dec.differed / trials
    assert abs(measured - predicted) < 4 * sd, (measured, predicted, clean)
    assert dec.decisions == trials and dec.oracle_queries == budget * trials


def test_the_full_budget_decision_is_robust_to_noise() -> None:
    """Durr-Hoyer's classical check only lets y improve, so noise costs rounds, not the choice:
    even a fully depolarizing machine finds the minimum of 4 with probability 1 - 4e-5."""
    costs = [3.0, 1.0, 4.0, 2.0]
    assert predicted_differ_rate(costs, parse_noise("depolarizing=1"), None) < 1e-4
    dec, ctl = wired(4, seed=7, noise=parse_noise("depolarizing=0.3"))
    assert all(dec.decide(costs, ctl).optimal for _ in range(50))


@pytest.mark.parametrize("n_actions", [4, 5, 8])
def test_a_noiseless_rounds_reused_output_decides_as_its_gates_do(n_actions: int) -> None:
    """Without noise a round's register is computed once and reused; seeded decision streams
    with and without the reuse must pick the same actions round for round, with the same
    counts, and the reused register must equal the gates' (to rounding)."""
    rng = np.random.default_rng(7)
    fast, fast_ctl = wired(n_actions, 11)
    slow = DecisionQCU(n_actions, np.random.default_rng(11), reuse_rounds=False)
    slow_ctl = QuantumController(slow, Actuator(slow.n_qubits, np.random.default_rng(12)))
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    registers: dict[str, np.ndarray] = {}

    def keep(name: str) -> Callable[[Round, StateVector], None]:
        def on_round(rnd: Round, register: StateVector) -> None:
            registers[name] = register.amplitudes.copy()

        return on_round

    for _ in range(60):
        costs = rng.integers(1, 20, n_actions).astype(float)
        a = fast.decide(costs, fast_ctl, keep("fast"))
        b = slow.decide(costs, slow_ctl, keep("slow"))
        assert (a.action, a.rounds, a.oracle_queries, a.gates) == (b.action, b.rounds, b.oracle_queries, b.gates)
        if "fast" in registers:
            seen.append((registers.pop("fast"), registers.pop("slow")))
    assert seen and all(np.allclose(x, y, atol=1e-12) for x, y in seen)
    assert fast.stats() == slow.stats()


def test_a_noisy_round_runs_its_gates_every_time() -> None:
    """With noise each run of a round is its own trajectory: nothing is reused."""
    noisy, _ = wired(4, 3, noise=parse_noise("depolarizing=0.05"))
    assert noisy._output((1,), 1) is None
    clean, _ = wired(4, 3)
    assert clean._output((1,), 1) is not None
