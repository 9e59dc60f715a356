"""A survey keeps the traffic rules navigate keeps: it obeys a directive, so two surveys
that meet head-on in a one-cell corridor get past each other.

The floor is the demo's (rooms_with_corridor) and so are the tasks: two surveys of column
12, a one-cell corridor with pockets at rows 0, 4, 8 and 12, walked in the same order from
opposite ends. One qubot must step aside into a pocket on the schedule's directive; a
survey that ignored directives waited there until its patience ran out.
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
