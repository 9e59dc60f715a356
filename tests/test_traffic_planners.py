"""The reference planners: CBS is optimal (equal to a brute-force joint search on tiny
instances), and every planner's paths obey the classic rules on seeded random
instances, a stopped agent (one that never moves) included."""

from __future__ import annotations

import numpy as np
import pytest

from qubot_fleet.traffic.bruteforce import optimal_cost_bruteforce
from qubot_fleet.traffic.cbs import solve_cbs
from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.instance import Instance, Solution, path_cost
from qubot_fleet.traffic.lifelong import TaskStream, run_lifelong
from qubot_fleet.traffic.planners import STEP_PLANNERS
from qubot_fleet.traffic.prioritized import plan_prioritized
from qubot_fleet.traffic.spacetime import Reservations, space_time_astar
from qubot_fleet.traffic.stepping import run_to_completion
from qubot_fleet.world.grid import World
from qubot_fleet.world.mapf_maps import random_map


def _open(rows: int, cols: int, walls: tuple[tuple[int, int], ...] = ()) -> Floor:
    blocked = np.zeros((rows, cols), dtype=bool)
    for w in walls:
        blocked[w] = True
    free = [(r, c) for r in range(rows) for c in range(cols) if not blocked[r, c]]
    return Floor(World("test", blocked, free[0], free[-1]))


def _random_instance(floor: Floor, agents: int, rng: np.random.Generator, stopped: int = 0) -> Instance:
    cells = floor.cells
    picks = rng.permutation(len(cells))
    starts = [cells[int(k)] for k in picks[: agents + stopped]]
    held = starts[agents:]
    pool = [cells[int(k)] for k in rng.permutation(len(cells)) if cells[int(k)] not in held]
    return Instance(floor, tuple(starts[:agents]), tuple(pool[:agents]), tuple(held))


def _tiny_instances() -> list[Instance]:
    """Seeded 2- and 3-agent instances on 3x3 and 3x4 floors, some with a wall or a
    stopped agent, each solvable (the brute force says which)."""
    rng = np.random.default_rng(24)
    out = []
    for k in range(14):
        floor = _open(3, 3 + k % 2, ((1, 1),) if k % 3 == 0 else ())
        out.append(_random_instance(floor, 2 + k % 2, rng, stopped=1 if k % 4 == 1 else 0))
    return out


@pytest.mark.parametrize("instance", _tiny_instances(), ids=lambda i: f"{i.agents}agents")
def test_cbs_cost_equals_brute_force(instance: Instance) -> None:
    brute = optimal_cost_bruteforce(instance)
    cbs = solve_cbs(instance)
    assert brute.status in ("solved", "infeasible")
    if brute.status == "infeasible":
        assert cbs.status == "infeasible"
        return
    assert cbs.solved and cbs.cost == brute.cost
    assert cbs.paths is not None and instance.conflicts(cbs.paths).classic == 0


def test_the_tiny_set_is_not_trivial() -> None:
    """Some tiny instance costs more than its agents' shortest paths (a CBS that ignored
    the others would fail the comparison above)."""
    extra = []
    for inst in _tiny_instances():
        brute = optimal_cost_bruteforce(inst)
        if brute.solved and brute.cost is not None:
            alone = sum(inst.floor.without(inst.stopped).distance(s, g) for s, g in zip(inst.starts, inst.goals))
            extra.append(brute.cost - alone)
    assert max(extra) > 0


def test_cbs_reports_its_budget_and_infeasibility() -> None:
    floor = _open(1, 4)
    swap = Instance(floor, ((0, 0), (0, 1)), ((0, 1), (0, 0)))  # two agents in a dead-end line
    assert solve_cbs(swap, max_nodes=3).status in ("budget", "infeasible")
    head_on = Instance(_open(3, 3), ((1, 0), (1, 2)), ((1, 2), (1, 0)))
    out = solve_cbs(head_on, max_nodes=0)
    assert out.status == "budget" and out.paths is None and "nodes" in out.reason
    walled = Instance(_open(1, 3), ((0, 0),), ((0, 2),), stopped=((0, 1),))
    assert solve_cbs(walled).status == "infeasible"


def test_space_time_astar_waits_for_a_reserved_cell() -> None:
    floor = _open(1, 3)
    table = Reservations()
    table.block((0, 1), 1)
    path = space_time_astar(floor, (0, 0), (0, 2), table)
    assert path == [(0, 0), (0, 0), (0, 1), (0, 2)]
    windowed = space_time_astar(floor, (0, 0), (0, 2), Reservations(), window=5)
    assert windowed is not None and len(windowed) == 6 and windowed[-1] == (0, 2)


def test_a_goal_is_not_taken_before_others_have_passed_it() -> None:
    floor = _open(2, 4)
    table = Reservations()
    table.reserve_path([(1, 0), (1, 1), (1, 2), (0, 2), (0, 3)])  # through (0, 2) at t = 3
    path = space_time_astar(floor, (0, 1), (0, 2), table)
    assert path is not None
    assert path_cost(path, (0, 2)) >= 4  # one move away, but it may settle there only after t = 3
    assert (path[3] if len(path) > 3 else path[-1]) != (0, 2)


def _check_paths(instance: Instance, out: Solution) -> None:
    assert out.paths is not None
    for i, path in enumerate(out.paths):
        assert path[0] == instance.starts[i] and path[-1] == instance.goals[i]
        for a, b in zip(path, path[1:]):
            assert b == a or b in instance.floor.neighbours(a)
            assert b not in instance.stopped
    assert instance.conflicts(out.paths).classic == 0


def _solvers() -> dict[str, object]:
    return {
        "prioritized": plan_prioritized,
        "cbs": lambda inst: solve_cbs(inst, 300),
        **{
            name: (lambda inst, name=name: run_to_completion(STEP_PLANNERS[name](inst.floor, 3), inst, 200))
            for name in ("pibt", "rhcr")
        },
    }


@pytest.mark.parametrize("name", ["prioritized", "cbs", "pibt", "rhcr"])
def test_every_planner_obeys_the_rules_on_random_instances(name: str) -> None:
    solve = _solvers()[name]
    rng = np.random.default_rng(7)
    solved = 0
    for k in range(12):
        floor = Floor(random_map(8, 8, 0.2, 100 + k))
        instance = _random_instance(floor, 2 + k % 5, rng, stopped=k % 2)
        out = solve(instance)  # type: ignore[operator]
        if out.solved:
            solved += 1
            _check_paths(instance, out)
    assert solved >= 8  # the rules are checked on most instances, not on none


def test_independent_agents_break_the_rules() -> None:
    """The check above is not vacuous: agents that ignore each other do collide."""
    instance = Instance(_open(1, 5), ((0, 0), (0, 4)), ((0, 4), (0, 0)))
    out = run_to_completion(STEP_PLANNERS["independent"](instance.floor, 0), instance, 20)
    assert out.paths is not None and instance.conflicts(out.paths).classic > 0


@pytest.mark.parametrize("name", ["pibt", "rhcr", "rhcr-gap"])
def test_lifelong_planners_never_collide_and_route_round_a_stopped_agent(name: str) -> None:
    floor = Floor(random_map(12, 12, 0.15, 5))
    stream = TaskStream(floor, 12, seed=3, stopped=frozenset({0, 1}))
    run = run_lifelong(floor, STEP_PLANNERS[name](floor, 3), stream, 150, clock=lambda: 0.0)
    assert run.conflicts.vertex == 0 and run.conflicts.swap == 0
    assert run.goals_reached > 0  # the others kept working around the stopped ones
    if name == "rhcr-gap":
        assert run.conflicts.following == 0  # the fleet's rule: no one enters a cell as its holder leaves
    else:
        assert run.conflicts.following > 0  # classic planners do follow: the check above can fail


@pytest.mark.parametrize("name", ["rhcr", "pibt"])
def test_a_warehouse_batch_finishes_despite_head_on_meetings(name: str) -> None:
    """16 agents in one-cell aisles: two meeting head-on must not swing back and forth
    for ever (RHCR once did, ordering them by trip length alone)."""
    from qubot_fleet.traffic.lifelong import run_batch
    from qubot_fleet.world.grid import load_world

    floor = Floor(load_world("warehouse"))
    batch = run_batch(floor, STEP_PLANNERS[name](floor, 0), TaskStream(floor, 16, seed=0), 300)
    assert batch.makespan is not None
    assert batch.conflicts.classic == 0
