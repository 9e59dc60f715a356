"""traffic.lifelong: the metrics on cases checked by hand, and the stream's promises
(seeded, the same for every planner, stopped agents out of it)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.independent import IndependentPlanner
from qubot_fleet.traffic.lifelong import TICK_S, TaskStream, run_batch, run_lifelong
from qubot_fleet.traffic.stepping import checked_step
from qubot_fleet.world.grid import Cell, World


def _line(n: int) -> Floor:
    return Floor(World("line", np.zeros((1, n), dtype=bool), (0, 0), (0, n - 1)))


class _Waiter:
    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
        return list(positions)


class _Ticking:
    """A clock that moves 2 ms per reading: each tick's planning takes exactly 2 ms."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 0.002
        return self.now


def test_one_agent_on_a_line_reaches_the_goals_the_stream_predicts() -> None:
    floor = _line(6)
    stream = TaskStream(floor, 1, seed=11)
    ticks = 100
    here, k, spent, expected = stream.starts()[0], 0, 0, 0
    while True:  # by hand: each goal costs exactly its distance along the line
        goal, k = stream.next_goal(0, k, here)
        spent += abs(goal[1] - here[1])
        if spent > ticks:
            break
        expected += 1
        here = goal
    run = run_lifelong(floor, IndependentPlanner(floor), stream, ticks, _Ticking())
    assert run.goals_reached == expected > 10
    assert run.wait_ticks == 0 and run.wait_share == 0.0
    assert run.throughput == pytest.approx(expected / (ticks * TICK_S / 60.0))
    assert run.conflicts.classic == 0
    assert np.allclose(run.plan_s, 0.002)


def test_agents_that_never_move_wait_every_tick_but_the_stopped_one() -> None:
    floor = _line(8)
    stream = TaskStream(floor, 3, seed=2, stopped=frozenset({1}))
    run = run_lifelong(floor, _Waiter(), stream, 50, _Ticking())
    assert run.moving == 2 and run.goals_reached == 0
    assert run.wait_ticks == 2 * 50 and run.wait_share == 1.0
    assert run.wait_per_goal_s is None and run.throughput == 0.0


def test_batch_makespan_is_the_longest_trip_when_no_one_meets() -> None:
    floor = Floor(World("open", np.zeros((6, 6), dtype=bool), (0, 0), (5, 5)))
    stream = TaskStream(floor, 1, seed=5)
    goal = stream.batch_goals()[0]
    assert goal is not None
    batch = run_batch(floor, IndependentPlanner(floor), stream, 100)
    assert batch.makespan == floor.distance(stream.starts()[0], goal)
    assert run_batch(floor, _Waiter(), stream, 7).makespan in (None, 0)


def test_the_stream_is_seeded_and_keeps_stopped_cells_out() -> None:
    floor = _line(3)  # the middle agent stopped cuts the line: each end keeps to its side
    a = TaskStream(floor, 1, seed=4)
    assert [a.goal(0, k) for k in range(20)] == [TaskStream(floor, 1, seed=4).goal(0, k) for k in range(20)]
    assert [a.goal(0, k) for k in range(20)] != [TaskStream(floor, 1, seed=5).goal(0, k) for k in range(20)]
    big = Floor(World("open", np.zeros((4, 4), dtype=bool), (0, 0), (3, 3)))
    s = TaskStream(big, 4, seed=1, stopped=frozenset({0}))
    dead = s.starts()[0]
    for i in (1, 2, 3):
        here, k = s.starts()[i], 0
        for _ in range(30):
            goal, k = s.next_goal(i, k, here)
            assert goal != here and goal != dead
            here = goal
    goals = s.batch_goals()
    assert goals[0] is None and len({g for g in goals if g is not None}) == 3 and dead not in goals


def test_a_planner_that_breaks_the_step_protocol_is_caught() -> None:
    floor = _line(5)

    class Teleport:
        def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
            return [(0, 4) for _ in positions]

    with pytest.raises(ValueError, match="not a move"):
        checked_step(floor, Teleport(), [(0, 0)], [(0, 4)])
    with pytest.raises(ValueError, match="stopped agent"):
        checked_step(floor, Teleport(), [(0, 3)], [None])  # a legal move, but of a stopped agent


def test_too_many_agents_are_refused() -> None:
    with pytest.raises(ValueError, match="do not fit"):
        TaskStream(_line(4), 3, seed=0)
