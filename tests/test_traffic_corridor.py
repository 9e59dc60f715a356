"""Head-on in a one-cell corridor: the traffic rules must get both sides past.

The floor is the demo's (rooms_with_corridor): column 12 is a one-cell corridor with
pockets at rows 0, 4, 8 and 12. Two surveys of the column from opposite ends (the demo's
tasks) pass because a survey obeys directives as navigate does; two queues of navigating
qubots pass because a deadlock with no legal joint move of its own takes in the qubots
queued behind it, and a queue backs up into a pocket.
"""

from __future__ import annotations

from qubot_fleet.robot.crowd import Crowd
from qubot_fleet.robot.traffic import joint_solver
from qubot_fleet.tasks.params import SurveyParams
from qubot_fleet.world.grid import load_world

COLUMN = [(r, 12) for r in range(13)]


def run(seed: int, starts: list[tuple[int, int]], ticks: int = 600) -> Crowd:
    floor = Crowd(load_world("rooms_with_corridor"), starts, seed=seed, solver_for=joint_solver, decision_budget=6)
    for i in range(len(starts)):
        assert floor.assign(i, f"s{i}", SurveyParams(cells=COLUMN, sensor="squid"))
    for _ in range(ticks):
        floor.tick()
        if len(floor.finals()) == len(starts):
            break
    return floor


def test_two_surveys_meeting_head_on_in_a_corridor_both_complete() -> None:
    for seed in (1, 2, 3):
        floor = run(seed, [(0, 11), (8, 12)])
        finals = floor.finals()
        assert floor.violations == [], seed
        assert {t: ev.event for t, ev in finals.items()} == {"s0": "completed", "s1": "completed"}, (seed, finals)
        results = [ev.result or {} for ev in finals.values()]
        assert all(len(r["readings"]) == len(COLUMN) for r in results), seed
        assert sum(r["directed_moves"] for r in results) > 0, seed  # the way past was a directive


def test_a_listed_cell_a_stopped_qubot_stands_on_is_skipped_not_waited_for() -> None:
    floor = Crowd(
        load_world("rooms_with_corridor"), [(0, 11), (6, 12)], seed=4, solver_for=joint_solver, decision_budget=6
    )
    floor.stop(1)  # dead on (6, 12), in the middle of the column
    assert floor.assign(0, "s0", SurveyParams(cells=COLUMN[:6] + [(6, 12)], sensor="hall"))
    for _ in range(300):
        floor.tick()
        if floor.finals():
            break
    ev = floor.finals()["s0"]
    assert ev.event == "completed", ev
    assert ev.result is not None and ev.result["skipped"] == [[6, 12]]
    assert len(ev.result["readings"]) == 6


def test_two_queues_meeting_head_on_in_a_corridor_back_up_and_all_arrive() -> None:
    """A and B meet head-on in column 12 between its pockets, each with a qubot queued
    behind it: the cycle {A, B} has no legal joint move of its own, so the group takes in
    the queues, and a queue backs up into a pocket. Without that, A and B waited until
    their patience ran out."""
    world = load_world("rooms_with_corridor")
    starts = [(5, 12), (6, 12), (4, 12), (7, 12)]
    goals = [(11, 12), (1, 12), (12, 12), (0, 12)]
    floor = Crowd(world, starts, seed=3, solver_for=joint_solver, decision_budget=6)
    for i, goal in enumerate(goals):
        assert floor.assign(i, f"n{i}", goal, wait_s=30.0)
    for _ in range(1200):
        floor.tick()
        if len(floor.finals()) == len(goals):
            break
    finals = floor.finals()
    assert floor.violations == []
    assert {t: ev.event for t, ev in finals.items()} == {f"n{i}": "completed" for i in range(4)}, finals
    assert floor.schedule.counts["deadlocks"] > 0 and floor.schedule.counts["directives"] > 0
