"""A group leader's choice of joint move: Durr-Hoyer on its MQCU where Grover pays, else a scan.

Why here: the search is the paper's Sec. 3.2 planning (the best action is an
unstructured minimum over action costs) with the group's 5^k joint moves as the
actions (traffic.joint holds the table).  The rule that decides between the two
methods is ``quantum.search.grover_pays``: Durr-Hoyer's budget ceil(22.5 sqrt N +
1.4 lg^2 N) must not exceed the N - 1 comparisons of a classical scan, which first
holds at N = 741, so k <= 4 (625 joint moves) scans and k >= 5 (3,125) searches.

The quantum search runs Durr-Hoyer's rounds (``quantum.search.DurrHoyerRounds``, the
same rules as the decision QCU's register) on an exact Grover path of the register's
2^n states (dense up to 4096, the subspace path beyond: a register of 17 qubits for
k = 7 is out of reach of gate-level trajectories), counting every oracle query
(iterates + checks).  Noise is the leader's decision QCU's model (``qubot --noise``),
applied to each round in the white-noise approximation (the one experiments.noise_table
uses for Table 1): the round's circuit has n H gates, j iterates of one oracle gate and
the 4n + 1 gates of the diffusion, and the controller's n CNOTs; each gate errs with
the depolarizing probability p, and each register qubit decoheres during each gate time
with probability 1 - exp(-gate_time / T2).  A round in which anything erred reads a
uniformly random basis state (the maximally mixed state is what a depolarized register
holds, and the later iterates leave it so); otherwise it reads the path's state.
Counting the oracle as one gate is the case most favourable to Grover: the register's
own compiled oracle (one multi-controlled Z per marked state, robot.decision.round_ops)
has ~N gates per iterate.  Gate for gate the approximation is pessimistic (some Pauli
errors leave the state as it was): on small registers it never overstates the exact
density matrix's chance of a marked reading (tests/test_joint_search.py).  The classical check T[x] < T[y] is exact, so noise never
makes the leader pick a worse move than one it already holds: it spends the budget on
useless rounds, and the minimum is found less often.

Whether the chosen move is the true minimum is computed beside the search (a classical
argmin), never used to choose it.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from qubot_fleet.quantum.exact import make_path
from qubot_fleet.quantum.noise import NoiseModel
from qubot_fleet.quantum.search import DurrHoyerRounds, durr_hoyer_budget, grover_pays
from qubot_fleet.robot.controller import Actuator, QuantumController
from qubot_fleet.robot.decision import DecisionQCU
from qubot_fleet.traffic.joint import JointSpace, execution_order
from qubot_fleet.world.grid import Cell, World

__all__ = ["METHODS", "JointChoice", "choose_joint_move", "gate_survival", "joint_method", "round_survival"]

METHODS = ("auto", "grover", "classical")
# gate-level rounds on 5^3 = 125 moves take ~2 s a decision noise-free, ~15 s with noise
REGISTER_MAX_QUBITS = 7


@dataclass(frozen=True)
class JointChoice:
    """The leader's chosen joint move and what choosing it cost.

    cells: each member's next cell, in the members' order.  valid: the move obeys the
    traffic rules (a noisy search that found no valid move says so; never propose it).
    order: the members that move, each after the holder of its target has left.
    optimal: its cost is the minimum of the table (a check, never used to choose).
    """

    cells: tuple[Cell, ...]
    index: int
    cost: float
    method: str
    oracle_queries: int
    classical_queries: int
    optimal: bool
    valid: bool
    order: tuple[int, ...]
    n_moves: int
    rounds: int = 0
    budget: int = 0
    queries_to_last_improvement: int = 0  # what a leader that knew when to stop would pay (0: not on 'register')
    best_cost: float = 0.0  # the table's minimum (checks beside the search, never used to choose)
    minima: int = 1  # joint moves tied at the least cost
    valid_moves: int = 0


def joint_method(n_moves: int, method: str = "auto") -> str:
    """'grover' or 'classical' for a table of ``n_moves`` (``auto``: ``grover_pays``)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "auto":
        return "grover" if grover_pays(n_moves) else "classical"
    return method


def round_survival(noise: NoiseModel, n_qubits: int, iterations: int) -> float:
    """P(no error in one round of ``iterations`` iterates, the oracle one gate): see the module doc."""
    n = int(n_qubits)
    return gate_survival(noise, n, n + int(iterations) * (1 + 4 * n + 1) + n)


def gate_survival(noise: NoiseModel, n_qubits: int, gates: int) -> float:
    """P(none of ``gates`` gates on an ``n_qubits`` register errs): (1 - p)^G exp(-G n t / T2)."""
    if noise.is_noiseless:
        return 1.0
    log_keep = gates * math.log1p(-min(noise.depolarizing, 1.0 - 1e-300))
    if math.isfinite(noise.t2):
        log_keep -= gates * int(n_qubits) * noise.gate_time / noise.t2
    return math.exp(log_keep)


def choose_joint_move(
    decision: DecisionQCU,
    world: World,
    members: Sequence[tuple[Cell, Cell | None]],
    occupied: Collection[Cell],
    rng: np.random.Generator,
    *,
    deadlocked: bool,
    method: str = "auto",
    path: str = "auto",
    max_queries: int | None = None,
) -> JointChoice:
    """The group's joint move of least cost, searched by ``method`` (see the module doc).

    ``members``: (cell, goal or None) per member, the leader among them; ``occupied``:
    cells held by qubots outside the group.  ``path``: the Grover simulator path
    ('auto', 'dense', 'subspace'), or 'register': the rounds gate by gate on a decision
    register of ceil(log2 5^k) qubits with the leader's noise model and measurement stream,
    its compiled oracle and trajectory noise (``DecisionQCU.decide``; k <= 3).  ``max_queries``: Durr-Hoyer's budget (None: its full
    budget for 5^k values; the decision QCU's own ``max_queries`` is sized for its single
    moves and is not used).  Raises ValueError for a group that breaks the rules (a member
    on a wall or an occupied cell, two on one cell) or has no legal joint move.
    """
    space = JointSpace.build(world, members, occupied, deadlocked=deadlocked)
    if not space.valid.any():
        raise ValueError("no joint move of this group obeys the traffic rules")
    costs = space.costs
    n = space.size
    chosen = joint_method(n, method)
    if chosen == "classical":
        index, queries, rounds, budget, last = int(np.argmin(costs)), 0, 0, 0, 0
    elif path == "register":
        index, queries, rounds, budget, last = _on_register(costs, decision, max_queries)
    else:
        index, queries, rounds, budget, last = _durr_hoyer(costs, decision, rng, path, max_queries)
    optimal = bool(costs[index] <= costs.min())
    valid = bool(space.valid[index])
    if chosen == "grover":
        decision.oracle_queries += queries
        decision.decisions += 1
        decision.differed += 0 if optimal else 1
    targets = space.target_cells(index)
    return JointChoice(
        cells=targets,
        index=index,
        cost=float(costs[index]),
        method=chosen,
        oracle_queries=queries,
        classical_queries=n - 1,
        optimal=optimal,
        valid=valid,
        order=execution_order(space.cells, targets) if valid else (),
        n_moves=n,
        rounds=rounds,
        budget=budget,
        queries_to_last_improvement=last,
        best_cost=float(costs.min()),
        minima=int(np.count_nonzero(costs <= costs.min())),
        valid_moves=int(np.count_nonzero(space.valid)),
    )


def _on_register(costs: np.ndarray, decision: DecisionQCU, max_queries: int | None) -> tuple[int, int, int, int, int]:
    """Durr-Hoyer gate by gate on a register sized for the table (module doc: the exact noise)."""
    n_qubits = max(1, (costs.size - 1).bit_length())
    if n_qubits > REGISTER_MAX_QUBITS:
        raise ValueError(f"path 'register' simulates up to {REGISTER_MAX_QUBITS} qubits (k <= 3), not {n_qubits}")
    register = DecisionQCU(costs.size, decision.rng, noise=decision.noise, max_queries=max_queries)
    controller = QuantumController(register, Actuator(register.n_qubits, decision.rng))
    d = register.decide(costs, controller)
    decision.gates += d.gates
    decision.round_measurements += d.measurements
    budget = durr_hoyer_budget(costs.size) if max_queries is None else int(max_queries)
    return d.action, d.oracle_queries, d.rounds, budget, 0


def _durr_hoyer(
    costs: np.ndarray, decision: DecisionQCU, rng: np.random.Generator, path_method: str, max_queries: int | None
) -> tuple[int, int, int, int, int]:
    """(index, oracle queries, rounds, budget, queries to the last improvement): Durr-Hoyer's rounds on a Grover path, noisy."""
    machine = DurrHoyerRounds(costs, max_queries=max_queries)
    machine.start(int(rng.integers(machine.n)))  # round 0: H and a measurement, a uniform index
    n_qubits = max(1, (machine.n - 1).bit_length())
    noise, noise_rng = decision.noise, decision.noise_rng
    path = None
    threshold = -1
    while (rnd := machine.next_round(rng)) is not None:
        if path is None or rnd.threshold != threshold:  # a new threshold: a new oracle
            path, threshold = make_path(machine.n, rnd.marked, path_method), rnd.threshold
        path.reset()
        path.iterate(rnd.iterations)
        if noise_rng.random() < round_survival(noise, n_qubits, rnd.iterations):
            machine.record(path.measure(rng))
        else:
            machine.record(int(noise_rng.integers(path.dim)))
    res = machine.result()
    return (
        int(res.index),
        int(res.oracle_queries),
        int(res.rounds),
        int(res.budget),
        int(res.queries_to_last_improvement),
    )
