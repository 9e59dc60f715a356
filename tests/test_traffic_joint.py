"""traffic/joint.py: the joint-move table's traffic rules, costs and execution order.

Each rule has a case where one joint move is legal but for that rule; the whole table is
compared with a brute-force loop (per joint move: the targets, then a step-by-step
execution that lets a qubot enter a cell only once its holder has left it)."""

from __future__ import annotations

import itertools
import time
from collections import deque

import numpy as np
import pytest

from qubot_fleet.traffic.joint import (
    IDLE_MOVE_COST,
    IN_THE_WAY,
    INVALID,
    UNREACHABLE,
    WAIT,
    JointSpace,
    decode,
    encode,
    execution_order,
    refusal,
    tie_weight,
)
from qubot_fleet.world.grid import DELTAS, World

UP, DOWN, LEFT, RIGHT = range(4)


def floor(rows: int = 5, cols: int = 6, walls: tuple[tuple[int, int], ...] = ()) -> World:
    blocked = np.zeros((rows, cols), dtype=bool)
    for w in walls:
        blocked[w] = True
    free = [(r, c) for r in range(rows) for c in range(cols) if not blocked[r, c]]
    return World("floor", blocked, free[0], free[-1])


def is_valid(space: JointSpace, moves: tuple[int, ...]) -> bool:
    return bool(space.valid[encode(moves)])


def test_encoding_is_base_five_member_zero_lowest() -> None:
    assert encode((RIGHT, UP, WAIT)) == RIGHT + UP * 5 + WAIT * 25
    for index in (0, 7, 124):
        assert encode(decode(index, 3)) == index
    with pytest.raises(ValueError):
        decode(125, 3)
    with pytest.raises(ValueError):
        encode((5, 0))


def test_a_target_must_be_a_free_cell_of_the_map() -> None:
    world = floor(walls=((2, 3),))
    space = JointSpace.build(world, [((2, 2), (0, 5)), ((4, 0), (0, 0))], [], deadlocked=False)
    assert not is_valid(space, (RIGHT, WAIT))  # into the wall
    assert is_valid(space, (UP, WAIT))
    edge = JointSpace.build(world, [((0, 0), (4, 5)), ((4, 5), (0, 0))], [], deadlocked=False)
    assert not is_valid(edge, (UP, WAIT)) and not is_valid(edge, (LEFT, WAIT))  # off the grid
    assert is_valid(edge, (DOWN, WAIT))


def test_a_target_must_not_be_occupied_by_a_non_member() -> None:
    world = floor()
    members = [((2, 2), (2, 5)), ((0, 0), (4, 0))]
    free = JointSpace.build(world, members, [], deadlocked=False)
    held = JointSpace.build(world, members, [(2, 3)], deadlocked=False)
    assert is_valid(free, (RIGHT, WAIT)) and not is_valid(held, (RIGHT, WAIT))


def test_two_members_never_target_one_cell() -> None:
    world = floor()
    space = JointSpace.build(world, [((2, 1), (2, 5)), ((2, 3), (2, 0))], [], deadlocked=False)
    assert not is_valid(space, (RIGHT, LEFT))  # both into (2, 2)
    assert is_valid(space, (RIGHT, UP))


def test_following_needs_the_holder_to_move_out() -> None:
    world = floor()
    space = JointSpace.build(world, [((2, 1), (2, 5)), ((2, 2), (2, 5))], [], deadlocked=False)
    assert not is_valid(space, (RIGHT, WAIT))  # the holder stays: its cell is its target too
    assert is_valid(space, (RIGHT, RIGHT))  # a train: the front moves, the back follows
    assert is_valid(space, (RIGHT, UP))


def test_no_two_members_swap_cells() -> None:
    world = floor()
    space = JointSpace.build(world, [((2, 1), (2, 5)), ((2, 2), (2, 0))], [], deadlocked=False)
    assert not is_valid(space, (RIGHT, LEFT))
    assert space.costs[encode((RIGHT, LEFT))] == INVALID


def test_no_rotation_of_a_block() -> None:
    world = floor()
    cells = [(1, 1), (1, 2), (2, 2), (2, 1)]  # clockwise round a 2 x 2 block
    space = JointSpace.build(world, [(c, (0, 5)) for c in cells], [], deadlocked=False)
    assert not is_valid(space, (RIGHT, DOWN, LEFT, UP))  # distinct targets, no swap: only the cycle rule
    assert not is_valid(space, (RIGHT, DOWN, LEFT, WAIT))  # the last holder stays
    assert is_valid(space, (UP, UP, LEFT, UP))  # member 0 leaves the block: a train, not a cycle
    six = [(1, 1), (1, 2), (1, 3), (2, 3), (2, 2), (2, 1)]
    big = JointSpace.build(world, [(c, (0, 5)) for c in six], [], deadlocked=False)
    assert not is_valid(big, (RIGHT, RIGHT, DOWN, LEFT, LEFT, UP))


def test_the_all_wait_move_is_ruled_out_only_in_a_deadlock() -> None:
    world = floor()
    members = [((2, 1), (2, 5)), ((2, 2), (2, 0))]
    assert is_valid(JointSpace.build(world, members, [], deadlocked=False), (WAIT, WAIT))
    stuck = JointSpace.build(world, members, [], deadlocked=True)
    assert not is_valid(stuck, (WAIT, WAIT)) and stuck.all_wait == encode((WAIT, WAIT))


def test_costs_sum_steps_and_distances_idle_members_pay_per_move() -> None:
    world = floor(walls=((1, 4), (2, 4), (3, 4), (4, 4), (0, 4)))  # column 4 cut off: (x, 5) unreachable
    space = JointSpace.build(world, [((2, 1), (2, 3)), ((0, 0), None)], [], deadlocked=False)
    # plus the priority tie-break, which stays below a quarter (it only orders equal costs)
    assert 0 < space.costs[encode((RIGHT, WAIT))] - (1 + 1) < 0.25
    assert 0 < space.costs[encode((LEFT, RIGHT))] - (1 + 3 + IDLE_MOVE_COST) < 0.25
    cut = JointSpace.build(world, [((2, 1), (2, 5)), ((0, 0), None)], [], deadlocked=False)
    assert cut.costs[encode((RIGHT, WAIT))] == 1 + UNREACHABLE < INVALID


def test_equal_costs_prefer_the_lower_member_s_progress() -> None:
    world = floor(rows=1, cols=7)  # head-on in a one-cell corridor: every shuffle costs the same
    members = [((0, 3), (0, 0)), ((0, 2), (0, 6))]  # member 0 goes left, member 1 right
    space = JointSpace.build(world, members, [], deadlocked=True)
    best = space.target_cells(int(np.argmin(space.costs)))
    assert best == ((0, 2), (0, 1))  # member 0 advances, member 1 backs off ahead of it


def test_occupied_cells_are_walls_for_the_distances() -> None:
    world = floor(rows=1, cols=6)
    open_ = JointSpace.build(world, [((0, 0), (0, 5)), ((0, 1), (0, 5))], [], deadlocked=False)
    walled = JointSpace.build(world, [((0, 0), (0, 5)), ((0, 1), (0, 5))], [(0, 3)], deadlocked=False)
    assert 0 < open_.costs[encode((WAIT, RIGHT))] - ((1 + 5) + (1 + 3)) < 0.25
    assert walled.costs[encode((WAIT, RIGHT))] == 2 * (1 + UNREACHABLE)


def test_bad_groups_are_refused() -> None:
    world = floor(walls=((0, 3),))
    for members, occupied in (
        ([((0, 3), None), ((1, 1), None)], []),  # on a wall
        ([((1, 1), None), ((1, 1), None)], []),  # two on one cell
        ([((1, 1), None), ((1, 2), None)], [(1, 2)]),  # a member listed as occupied
        ([((1, 1), (9, 9)), ((1, 2), None)], []),  # goal off the grid
    ):
        with pytest.raises(ValueError):
            JointSpace.build(world, members, occupied, deadlocked=False)


# -- brute force ----------------------------------------------------------------------


def bfs(world: World, goal: tuple[int, int], walls: set[tuple[int, int]]) -> dict[tuple[int, int], int]:
    dist = {goal: 0} if world.is_free(goal) and goal not in walls else {}
    queue = deque(dist)
    while queue:
        r, c = queue.popleft()
        for dr, dc in DELTAS:
            n = (r + dr, c + dc)
            if world.is_free(n) and n not in walls and n not in dist:
                dist[n] = dist[(r, c)] + 1
                queue.append(n)
    return dist


def brute_force(world: World, members, occupied, deadlocked: bool) -> tuple[np.ndarray, np.ndarray]:
    k = len(members)
    held = set(occupied)
    dists = [None if g is None else bfs(world, g, held) for _, g in members]
    valid, costs = [], []
    for moves in itertools.product(range(5), repeat=k):
        moves = moves[::-1]  # itertools varies the last fastest; member 0 is the lowest digit
        targets = []
        for (cell, _), a in zip(members, moves):
            dr, dc = DELTAS[a] if a < WAIT else (0, 0)
            targets.append((cell[0] + dr, cell[1] + dc))
        ok = all(world.is_free(t) and t not in held for t in targets)
        ok = ok and not (deadlocked and all(a == WAIT for a in moves))
        if ok:
            try:
                execution_order([c for c, _ in members], targets)
            except ValueError:
                ok = False
        cost = 0.0
        ways = [(d, d.get(c, UNREACHABLE)) for (c, _), d in zip(members, dists) if d is not None]
        for i, ((_cell, goal), t, d, a) in enumerate(zip(members, targets, dists, moves)):
            if goal is None:
                cost += 0.0 if a == WAIT else IDLE_MOVE_COST
                cost += IN_THE_WAY if any(dj.get(t, UNREACHABLE) < here for dj, here in ways) else 0.0
            else:
                cost += 1 + d.get(t, UNREACHABLE)
                if t in d:
                    cost += tie_weight(world, k) * (k - i) * min(d[t], world.rows * world.cols)
        valid.append(ok)
        costs.append(cost if ok else INVALID)
    return np.array(valid), np.array(costs)


def random_case(rng: np.random.Generator, k: int):
    rows, cols = int(rng.integers(3, 6)), int(rng.integers(3, 6))
    blocked = rng.random((rows, cols)) < 0.15
    world = World("rnd", blocked, (0, 0), (0, 0)) if not blocked[0, 0] else None
    if world is None:
        blocked[0, 0] = False
        world = World("rnd", blocked, (0, 0), (0, 0))
    free = world.free_cells()
    rng.shuffle(free)
    if len(free) < k + 2:
        return None
    cells = free[:k]
    occupied = free[k : k + int(rng.integers(0, 3))]
    goals = [None if rng.random() < 0.25 else free[int(rng.integers(len(free)))] for _ in range(k)]
    return world, list(zip(cells, goals)), occupied, bool(rng.random() < 0.5)


def test_the_table_equals_a_brute_force_loop_on_small_groups() -> None:
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 40:
        case = random_case(rng, int(rng.integers(2, 5)))
        if case is None:
            continue
        world, members, occupied, deadlocked = case
        space = JointSpace.build(world, members, occupied, deadlocked=deadlocked)
        valid, costs = brute_force(world, members, occupied, deadlocked)
        assert np.array_equal(space.valid, valid), (members, occupied)
        assert np.array_equal(space.costs, costs)
        assert space.costs.min() == costs.min()
        checked += 1


def test_refusal_of_one_move_agrees_with_the_table() -> None:
    """A schedule's check of one proposal says no exactly where the table says illegal."""
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 15:
        case = random_case(rng, int(rng.integers(2, 4)))
        if case is None:
            continue
        world, members, occupied, deadlocked = case
        space = JointSpace.build(world, members, occupied, deadlocked=deadlocked)
        for index in range(space.size):
            reason = refusal(world, members, occupied, space.target_cells(index), deadlocked=deadlocked)
            assert (reason is None) == bool(space.valid[index]), (members, index, reason)
        checked += 1
    assert "one move" in (
        refusal(floor(), [((0, 0), None), ((2, 2), None)], [], [(0, 2), (2, 2)], deadlocked=False) or ""
    )
    assert "3 cells" in (refusal(floor(), [((0, 0), None), ((2, 2), None)], [], [(0, 0)] * 3, deadlocked=False) or "")


def test_rotations_are_found_on_a_crowded_open_floor() -> None:
    """Four members on a 2 x 2 block and two beside it: the brute force sees every cycle."""
    world = floor(4, 4)
    members = [((1, 1), (3, 3)), ((1, 2), (3, 0)), ((2, 2), (0, 0)), ((2, 1), (0, 3)), ((0, 1), None), ((3, 2), None)]
    space = JointSpace.build(world, members, [], deadlocked=True)
    valid, _ = brute_force(world, members, [], True)
    assert np.array_equal(space.valid, valid)


def test_execution_order_lets_the_front_of_a_train_go_first() -> None:
    cells = [(2, 1), (2, 2), (2, 3)]
    assert execution_order(cells, [(2, 2), (2, 3), (2, 4)]) == (2, 1, 0)
    assert execution_order(cells, [(2, 1), (1, 2), (2, 2)]) == (1, 2)  # member 0 waits
    for bad in ([(2, 2), (2, 1), (2, 3)], [(2, 2), (2, 2), (2, 4)]):
        with pytest.raises(ValueError):
            execution_order(cells, bad)


def test_seven_members_in_well_under_100_ms() -> None:
    """5^7 = 78,125 joint moves; the best of three builds (the machine is shared)."""
    world = floor(12, 12)
    members = [
        ((5, 5), (0, 0)),
        ((5, 6), (0, 11)),
        ((6, 5), (11, 0)),
        ((6, 6), (11, 11)),
        ((4, 5), (10, 5)),
        ((5, 4), (5, 10)),
        ((7, 6), None),
    ]
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        space = JointSpace.build(world, members, [(4, 6)], deadlocked=True)
        best = min(best, time.perf_counter() - t0)
    assert space.size == 78125 and space.valid.any()
    assert best < 0.1
