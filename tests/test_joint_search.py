"""robot/joint_search.py: the leader's joint-move choice, Durr-Hoyer or a scan, under noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qubot_fleet.experiments.joint_search import make_instance, open_grid
from qubot_fleet.quantum.noise import NOISELESS, NoiseModel, parse_noise
from qubot_fleet.quantum.search import durr_hoyer_budget, grover_pays
from qubot_fleet.robot.decision import DecisionQCU, round_ops
from qubot_fleet.robot.decision_model import round_distribution
from qubot_fleet.robot.joint_search import choose_joint_move, gate_survival, joint_method, round_survival
from qubot_fleet.stats import wilson
from qubot_fleet.traffic.joint import JointSpace, execution_order
from qubot_fleet.world.grid import World

WORLD = open_grid(10, 10)


def decide(k: int, seed: int, noise: NoiseModel = NOISELESS, method: str = "grover"):
    inst = make_instance(WORLD, k, np.random.default_rng([1, k, seed]))
    qcu = DecisionQCU(4, np.random.default_rng([2, seed]), noise=noise)
    choice = choose_joint_move(
        qcu, WORLD, inst.members, inst.occupied, np.random.default_rng([3, seed]), deadlocked=True, method=method
    )
    return inst, qcu, choice


def test_the_method_switches_where_the_budget_falls_below_a_scan() -> None:
    assert durr_hoyer_budget(740) > 739 and durr_hoyer_budget(741) <= 740
    assert not grover_pays(740) and grover_pays(741)
    assert [joint_method(5**k) for k in range(2, 8)] == ["classical"] * 3 + ["grover"] * 3
    assert joint_method(5**7, "classical") == "classical" and joint_method(25, "grover") == "grover"
    with pytest.raises(ValueError):
        joint_method(25, "quantum")
    assert decide(4, 0, method="auto")[2].method == "classical"
    assert decide(5, 0, method="auto")[2].method == "grover"


def test_a_lean_budget_is_spent_exactly_and_finds_the_minimum_less_often() -> None:
    full = sum(decide(7, seed)[2].optimal for seed in range(20))
    lean = []
    for seed in range(20):
        inst = make_instance(WORLD, 7, np.random.default_rng([1, 7, seed]))
        qcu = DecisionQCU(4, np.random.default_rng([2, seed]), max_queries=8)  # its single-move budget: unused
        c = choose_joint_move(
            qcu, WORLD, inst.members, inst.occupied, np.random.default_rng([3, seed]), deadlocked=True,
            method="grover", max_queries=60,
        )  # fmt: skip
        assert c.oracle_queries <= 60 and c.budget == 60
        lean.append(c.optimal)
    assert sum(lean) <= full - 10  # 60 queries for 78,125 moves: seeded, observed 1/20 against 20/20


def test_a_classical_scan_takes_the_argmin_and_spends_no_oracle_query() -> None:
    inst, qcu, choice = decide(4, 1, method="classical")
    space = JointSpace.build(WORLD, inst.members, inst.occupied, deadlocked=True)
    assert choice.index == int(np.argmin(space.costs)) and choice.optimal and choice.valid
    assert choice.oracle_queries == 0 and choice.classical_queries == 5**4 - 1
    assert qcu.oracle_queries == 0 and qcu.decisions == 0


def test_a_grover_choice_is_counted_on_the_decision_qcu_and_executable() -> None:
    inst, qcu, choice = decide(5, 2)
    space = JointSpace.build(WORLD, inst.members, inst.occupied, deadlocked=True)
    assert choice.method == "grover" and choice.oracle_queries == durr_hoyer_budget(5**5)
    assert qcu.oracle_queries == choice.oracle_queries and qcu.decisions == 1
    assert choice.cells == space.target_cells(choice.index) and choice.cost == space.costs[choice.index]
    assert choice.optimal == bool(space.costs[choice.index] <= space.costs.min())
    assert choice.order == execution_order(space.cells, choice.cells)
    held = {c for c, _ in inst.members}
    for i in choice.order:  # each mover's target has been left by its holder
        assert choice.cells[i] not in held
        held.discard(inst.members[i][0])
        held.add(choice.cells[i])


def test_the_register_path_runs_the_gates_on_a_register_sized_for_the_table() -> None:
    """k = 2: 25 moves on 5 qubits, gate by gate (compiled oracle, controller, actuator)."""
    for seed in range(4):
        inst = make_instance(WORLD, 2, np.random.default_rng([1, 2, seed]))
        qcu = DecisionQCU(4, np.random.default_rng([2, seed]))
        c = choose_joint_move(
            qcu, WORLD, inst.members, inst.occupied, np.random.default_rng(seed), deadlocked=True,
            method="grover", path="register",
        )  # fmt: skip
        assert c.optimal and c.valid and c.oracle_queries == durr_hoyer_budget(25)
        assert qcu.gates > c.oracle_queries and qcu.round_measurements >= c.rounds + 1  # round 0, redrawn past 24
    inst = make_instance(WORLD, 4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="qubits"):
        choose_joint_move(
            DecisionQCU(4, np.random.default_rng(0)), WORLD, inst.members, inst.occupied, np.random.default_rng(0),
            deadlocked=True, method="grover", path="register",
        )  # fmt: skip


def test_grover_finds_the_true_minimum_over_seeds() -> None:
    """40 decisions on the dense path (k = 5) and 40 on the subspace path (k = 7), noise-free.

    Margin: at most 2 misses of each 40. Durr-Hoyer's budget guarantees only p >= 1/2;
    docs/quantum.md measured 1400/1400. If the true rate were 0.99, 3 or more misses of 40
    would happen with probability 0.0075."""
    for k in (5, 7):
        found = sum(decide(k, seed)[2].optimal for seed in range(40))
        assert found >= 38, (k, found)


def test_noise_lowers_success_measurably() -> None:
    """Same groups and streams, k = 6: noise-free against depolarizing 0.003 per gate.

    Seeded (observed 40/40 and 17/40); the assert asks only that the Wilson 95% intervals
    do not overlap, so a noise that changed nothing would fail it."""
    noisy_model = parse_noise("depolarizing=0.003")
    clean = sum(decide(6, seed)[2].optimal for seed in range(40))
    noisy = sum(decide(6, seed, noisy_model)[2].optimal for seed in range(40))
    assert wilson(clean, 40)[0] > wilson(noisy, 40)[1], (clean, noisy)


def test_round_survival_is_the_product_over_the_rounds_gates() -> None:
    assert round_survival(NOISELESS, 10, 100) == 1.0
    p = 0.01
    model = NoiseModel(depolarizing=p)
    n, j = 5, 3
    assert math.isclose(round_survival(model, n, j), (1 - p) ** (n + j * (4 * n + 2) + n))
    assert round_survival(model, n, j + 1) < round_survival(model, n, j)
    t2 = NoiseModel(t1=1e-5, t2=1e-5, gate_time=1e-8)
    assert math.isclose(round_survival(t2, 2, 0), math.exp(-4 * 2 * 1e-8 / 1e-5))


def test_white_noise_rounds_are_conservative_against_the_exact_channel() -> None:
    """The approximation (any error leaves a uniform reading) against the density matrix of
    the same compiled round (robot.decision_model), gate for gate: it never overstates the
    chance of reading a marked state, and is within 0.15 of it on 3 qubits (6 with the
    actuator's: the density matrices of 4 qubits take minutes)."""
    model = NoiseModel(depolarizing=0.03)
    for n, marked in ((3, [5]), (3, [1, 6])):
        dim, m = 1 << n, len(marked)
        theta = math.asin(math.sqrt(m / dim))
        for j in (1, 2, 4):
            exact = float(round_distribution(n, marked, j, model)[marked].sum())
            keep = gate_survival(model, n, len(round_ops(n, marked, j)) + n)
            approx = keep * math.sin((2 * j + 1) * theta) ** 2 + (1 - keep) * m / dim
            assert approx <= exact + 1e-9 and exact - approx < 0.15, (n, j, exact, approx)


def test_a_group_with_no_legal_move_is_refused() -> None:
    blocked = np.ones((3, 4), dtype=bool)
    blocked[1, 1] = blocked[1, 2] = False  # two qubots in a closed two-cell pocket
    world = World("pocket", blocked, (1, 1), (1, 2))
    qcu = DecisionQCU(4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="no joint move"):
        choose_joint_move(
            qcu, world, [((1, 1), (1, 2)), ((1, 2), (1, 1))], [], np.random.default_rng(0), deadlocked=True
        )
