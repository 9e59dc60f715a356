"""Learners: reproducible per seed, reach the optimum within the documented budgets.

Budgets and rates come from the 20-seed runs in docs/learning.md; each test runs a
small pinned batch and asserts a bound with a margin stated beside it, so a learner
that stops learning fails while ordinary seed-to-seed spread does not.
"""

from __future__ import annotations

import numpy as np
import pytest

from qubot_fleet.learning.learners import QRL, QRLGrover, QRLGroverAA, make_learner, parse_algorithm
from qubot_fleet.learning.train import converged_episode, greedy_lengths, greedy_path, train, train_batch
from qubot_fleet.world.grid import World, load_world, parse_map

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)

# The second map, built here: a room whose only door is on its right-hand side, so a
# learner must go around it; the shortest route from S to G is 8 moves.
SECOND_MAP = """\
# test map: room with one door
.......
.#####.
.#G..#.
.###.#.
S......
"""


@pytest.fixture(scope="module")
def rooms() -> World:
    return load_world("rooms_with_corridor")


@pytest.fixture(scope="module")
def second() -> World:
    world = parse_map(SECOND_MAP, "room_with_door")
    assert world.optimal_moves() == 8
    return world


ALL = ["qrl", "qrl-grover", "qrl-grover-aa", "q-learning", "q-learning-softmax", "sarsa", "sarsa-softmax"]


@pytest.mark.parametrize("algorithm", ALL)
def test_a_seed_is_the_same_alone_or_in_a_batch(second: World, algorithm: str) -> None:
    batch = train_batch(second, algorithm, 6, 0.2, [4, 9, 13], max_steps=200)
    alone = train(second, algorithm, 6, 0.2, seed=9, max_steps=200)
    assert alone.curve == [int(x) for x in batch.steps[1]]
    assert np.allclose(alone.values, batch.values[1]) and np.allclose(alone.table, batch.table[1])
    # and seeds differ from one another (the streams are not shared)
    assert not np.array_equal(batch.steps[0], batch.steps[2])


# Shipped map: (algorithm, alpha, pinned seeds, episode budget).  From the 20-seed,
# 400-episode runs in docs/learning.md (a seed's run is the same alone or in a batch):
#   qrl 0.2 (lambda 1): seeds 0, 1, 2 settle after 170, 163, 211 episodes -> budget 250 (margin 39)
#   q-learning 0.1: seeds 2, 3, 4 after 59, 45, 45 -> budget 100 (margin 41)
#   q-learning-softmax 0.1: seeds 0, 2, 3 after 32, 22, 25 -> budget 60 (margin 28)
#   sarsa-softmax 0.5: seeds 0, 1, 4 after 81, 74, 68 -> budget 120 (margin 39)
#   qrl-grover-aa 0.2 (k 0.25): seeds 1, 5, 7 after 76, 80, 78 -> budget 120 (margin 40)
# sarsa with epsilon-greedy and qrl-grover (the 2008 rule as written) do not settle on this map with the default
# rewards (documented); they are checked on the second map and by their mechanism.
SHIPPED_BUDGETS = [
    ("qrl", 0.2, [0, 1, 2], 250),
    ("q-learning", 0.1, [2, 3, 4], 100),
    ("q-learning-softmax", 0.1, [0, 2, 3], 60),
    ("sarsa-softmax", 0.5, [0, 1, 4], 120),
    ("qrl-grover-aa", 0.2, [1, 5, 7], 120),
]


# A few seconds of CPU each; the timeout is generous only because a loaded shared
# machine can stretch wall time many times over.
@pytest.mark.timeout(600)
@pytest.mark.parametrize("algorithm, alpha, seeds, budget", SHIPPED_BUDGETS)
def test_reaches_the_24_move_optimum_on_the_shipped_map(
    rooms: World, algorithm: str, alpha: float, seeds: list[int], budget: int
) -> None:
    res = train_batch(rooms, algorithm, budget, alpha, seeds=seeds)
    conv = res.converged()
    assert res.optimum == 24
    assert all(c is not None for c in conv), conv
    for i in range(len(conv)):
        path = greedy_path(rooms, res.table[i])  # the greedy policy really walks 24 moves to G
        assert path is not None and len(path) - 1 == 24
        assert path[0] == rooms.start and path[-1] == rooms.goal
    # qrl at alpha = 0.20 is the paper's "does not converge" case; docs/learning.md
    # reports that with these rewards it converges (20/20 seeds): this is that claim.


def test_a_sweep_row_is_the_same_as_its_own_run(second: World) -> None:
    from qubot_fleet.learning.train import train_sweep

    rows = train_sweep(second, "q-learning-softmax", 8, [0.05, 0.5], seeds=[3], max_steps=200)
    alone = train_batch(second, "q-learning-softmax", 8, 0.5, seeds=[3], max_steps=200)
    assert np.array_equal(rows[1].steps, alone.steps) and np.allclose(rows[1].table, alone.table)
    assert not np.allclose(rows[0].table, rows[1].table)  # alpha really is per row


@pytest.mark.parametrize("algorithm", ["qrl", "q-learning", "q-learning-softmax", "sarsa", "sarsa-softmax"])
def test_reaches_the_optimum_on_a_second_map(second: World, algorithm: str) -> None:
    res = train_batch(second, algorithm, 150, 0.2 if algorithm == "qrl" else 0.5, seeds=range(4), max_steps=500)
    conv = res.converged()
    # Margin: on this small map every seed settles well inside 150 episodes; ask for 3 of 4.
    assert sum(c is not None for c in conv) >= 3, conv
    assert all(g == 8 for g in res.greedy[:, -1] if g >= 0)


def test_qrl_grover_update_is_one_grover_iteration(second: World) -> None:
    """With 4 actions one iteration from uniform makes the chosen action certain, and a
    second one on the same action rotates past it back to uniform probabilities: the
    over-rotation docs/learning.md blames for qrl-grover not settling."""
    learner = QRLGrover(second.n_states, 4, seeds=[0], alpha=0.5, k=0.05)
    idx, s = np.array([0]), np.array([7])
    big = np.array([40.0])  # k * (r + V) = 2 -> capped at L = 1
    learner.update(idx, s, np.array([2]), big, np.array([8]), np.array([False]))
    assert learner.table()[0, 7] == pytest.approx([0, 0, 1, 0], abs=1e-12)
    learner.update(idx, s, np.array([2]), big, np.array([8]), np.array([False]))
    assert learner.table()[0, 7] == pytest.approx([0.25] * 4, abs=1e-12)
    small = np.array([5.0])  # k * (r + V) < 1 -> L = 0, no change
    before = learner.table()[0, 7].copy()
    learner.update(idx, s, np.array([1]), small, np.array([8]), np.array([False]))
    assert np.allclose(learner.table()[0, 7], before)


def test_qrl_grover_trains_but_does_not_settle(second: World) -> None:
    """docs/learning.md: qrl-grover as specified never settles (0/20 seeds on the shipped
    map at every alpha; capped episodes on this map).  Here: it does amplify (some
    registers become certain), keeps every register normalised, and does not converge."""
    res = train_batch(second, "qrl-grover", 30, 0.2, seeds=range(4), max_steps=500)
    assert res.amplitudes is not None
    assert np.allclose(np.sum(res.amplitudes**2, axis=-1), 1.0)
    assert np.any(res.table.max(axis=-1) > 0.999)
    assert all(c is None for c in res.converged())


def test_qrl_grover_aa_amplifies_from_the_current_state_and_demotes() -> None:
    """Promotion reflects about the current register with the cap from |C_a| (no
    over-rotation: a certain action stays certain); a negative TD error demotes."""
    learner = QRLGroverAA(3, 4, seeds=[0], alpha=0.5, gamma=1.0, k=0.25)
    idx, s, nxt, live = np.array([0]), np.array([0]), np.array([1]), np.array([False])
    learner.update(idx, s, np.array([2]), np.array([40.0]), nxt, live)  # delta 40 -> L = min(10, cap 1)
    assert learner.table()[0, 0] == pytest.approx([0, 0, 1, 0], abs=1e-12)
    learner.V[0, 0] = 0.0
    learner.update(idx, s, np.array([2]), np.array([40.0]), nxt, live)  # certain: cap 0, unchanged
    assert learner.table()[0, 0] == pytest.approx([0, 0, 1, 0], abs=1e-12)
    # From a register that is not uniform the rotation is about that register:
    # |C_a| = sin(phi) -> sin((2L + 1) phi) with L = int(pi/(4 phi) - 1/2) = 3 here (k delta = 10).
    psi = np.array([0.8, 0.2, 0.4, 0.4])
    psi /= np.linalg.norm(psi)
    learner.amp[0, 2] = psi
    learner.V[0, 2] = 0.0
    learner.update(idx, np.array([2]), np.array([1]), np.array([40.0]), nxt, live)
    phi = np.arcsin(psi[1])
    assert int(np.pi / (4 * phi) - 0.5) == 3
    assert abs(learner.amplitudes()[0, 2, 1]) == pytest.approx(np.sin(7 * phi), abs=1e-12)
    # Demotion: a certain action with delta <= -1/k goes back to probability 1/4.
    learner.V[0, 0] = 10.0
    learner.update(idx, s, np.array([2]), np.array([-1.0]), nxt, live)  # delta = -1 + V(s') - 10 < -4
    assert learner.table()[0, 0] == pytest.approx([0.25] * 4, abs=1e-12)
    # and a demotion never raises the action (rotating past zero is refused).
    before = learner.table()[0, 0].copy()
    learner.V[0, 0] = 10.0
    learner.update(idx, s, np.array([2]), np.array([-1.0]), nxt, live)
    assert learner.table()[0, 0][2] <= before[2] + 1e-12
    assert np.allclose(learner.table().sum(axis=-1), 1.0)


def test_sarsa_blocked_move_bootstraps_from_its_own_state() -> None:
    """docs/learning.md finding 7: a wall bump's SARSA target is -1 + gamma Q(s, a') with
    a' the next action in the same state, so Q(s, wall) ends just below the state's best
    action (and exploration noise can lift it above); the goal move's target is r alone."""
    sarsa = make_learner("sarsa", 3, 4, [0], 0.5, epsilon=0.0)
    idx, s = np.array([0]), np.array([0])
    sarsa.Q[0, 0] = [50.0, 10.0, 20.0, 30.0]
    sarsa.update(idx, s, np.array([1]), np.array([-1.0]), s, np.array([False]))  # bump: s' = s
    assert sarsa.Q[0, 0, 1] == pytest.approx(10.0 + 0.5 * (-1.0 + 0.99 * 50.0 - 10.0))
    assert sarsa.act(idx, s)[0] == 0  # the next action is the one bootstrapped from
    sarsa.Q[0, 2] = [0.0, 0.0, 0.0, 5.0]
    sarsa.update(idx, np.array([2]), np.array([3]), np.array([100.0]), np.array([1]), np.array([True]))
    assert sarsa.Q[0, 2, 3] == pytest.approx(5.0 + 0.5 * (100.0 - 5.0))  # Q(G, .) = 0: target is r
    # and Q(G, .) does stay 0 in training: episodes end on entering G, so it is never updated.
    world = parse_map(SECOND_MAP, "room_with_door")
    res = train_batch(world, "sarsa", 20, 0.5, seeds=[0, 1], max_steps=200)
    assert np.all(res.table[:, world.goal[0], world.goal[1]] == 0.0)
    assert np.any(res.table > 0)


def test_qrl_update_is_the_papers_rule() -> None:
    q = QRL(3, 4, seeds=[0], alpha=0.5, gamma=0.9, lam=0.1)
    q.V[0, 1] = 2.0
    q.update(np.array([0]), np.array([0]), np.array([3]), np.array([1.0]), np.array([1]), np.array([False]))
    assert q.V[0, 0] == pytest.approx(0.5 * (1.0 + 0.9 * 2.0))
    c = np.full(4, 0.5)
    c[3] *= np.exp(0.1 * (1.0 + 2.0))
    c /= np.linalg.norm(c)
    assert np.allclose(q.amplitudes()[0, 0], c)
    # Log space: a huge reward neither overflows nor loses normalisation.
    q.update(np.array([0]), np.array([0]), np.array([1]), np.array([1e6]), np.array([1]), np.array([False]))
    p = q.table()[0, 0]
    assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0) and p[1] == pytest.approx(1.0)


def test_helpers_and_errors(rooms: World) -> None:
    assert converged_episode(np.array([-1, 30, 24, 24]), 24) == 3
    assert converged_episode(np.array([24, 24, 30]), 24) is None
    assert converged_episode(np.array([24, 24]), 24) == 1
    # greedy_lengths on the BFS policy gives the BFS distance.
    dist = rooms.distances_to()
    policy = np.zeros((1, rooms.n_states), dtype=np.int64)
    for s in range(rooms.n_states):
        nxt = rooms.transitions[s]
        policy[0, s] = int(np.argmin([dist[rooms.cell(x)] for x in nxt]))
    assert greedy_lengths(rooms, policy, rooms.index(rooms.start), rooms.index(rooms.goal))[0] == 24
    assert greedy_lengths(rooms, np.zeros_like(policy), rooms.index(rooms.start), rooms.index(rooms.goal))[0] == -1
    assert parse_algorithm("sarsa-softmax") == ("sarsa", "softmax")
    assert parse_algorithm("q-learning") == ("q-learning", "epsilon")
    with pytest.raises(ValueError, match="unknown algorithm"):
        make_learner("dqn", 4, 4, [0], 0.1)
    with pytest.raises(ValueError, match="alpha"):
        make_learner("qrl", 4, 4, [0], 1.5)
    with pytest.raises(ValueError, match="no hyperparameter"):
        make_learner("qrl", 4, 4, [0], 0.1, epsilon=0.2)
    with pytest.raises(ValueError, match="blocked"):
        train(rooms, "qrl", 1, 0.1, start=(1, 1))


def test_closed_form_amplifications_match_amplify() -> None:
    """The learners' closed forms are the same maps as quantum.grover.amplify (1e-12)."""
    from qubot_fleet.learning.qrl_grover import amplify_about_self, grover_once_uniform
    from qubot_fleet.quantum.grover import amplify

    rng = np.random.default_rng(7)
    for n_actions in (2, 4, 5, 8):
        x = rng.normal(size=(200, n_actions))
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        good = rng.integers(0, n_actions, size=200)
        np.testing.assert_allclose(grover_once_uniform(x, good), amplify(x, good, 1), atol=1e-12)
        # promotion: |x_good| <= 1/2 as the cap guarantees, 1-3 iterations
        x[np.arange(200), good] *= 0.5 / np.maximum(0.5, np.abs(x[np.arange(200), good]))
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        its = rng.integers(1, 4, size=200)
        np.testing.assert_allclose(amplify_about_self(x, good, its), amplify(x, good, its, about=x), atol=1e-12)
