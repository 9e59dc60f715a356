"""Macro-action navigation: generated maps, the waypoint planner, Durr-Hoyer over waypoints."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from qubot_fleet.experiments.grover_navigate import budget_crossover, decision_sweep, measured_crossover
from qubot_fleet.quantum.search import durr_hoyer_budget, durr_hoyer_expected
from qubot_fleet.robot.waypoints import WaypointPlanner, waypoint_route
from qubot_fleet.world.frontier import bfs_distances
from qubot_fleet.world.grid import load_world, parse_map
from qubot_fleet.world.largemaps import generate_map


def test_generated_map_is_seeded_connected_and_round_trips() -> None:
    a = generate_map(96, 80, obstacles=0.3, seed=5)
    b = generate_map(96, 80, obstacles=0.3, seed=5)
    c = generate_map(96, 80, obstacles=0.3, seed=6)
    assert np.array_equal(a.blocked, b.blocked) and (a.start, a.goal) == (b.start, b.goal)
    assert not np.array_equal(a.blocked, c.blocked)
    reach = bfs_distances(~a.blocked, [a.start])
    assert np.all(np.isfinite(reach[~a.blocked])), "a free cell the start cannot reach"
    assert np.isfinite(reach[a.goal]) and reach[a.goal] >= 96 + 80 - 2  # corner to corner
    assert 0.3 <= a.blocked.mean() < 0.45  # the target share, plus the pockets walled in
    back = parse_map(a.text, "again")
    assert np.array_equal(back.blocked, a.blocked) and (back.start, back.goal) == (a.start, a.goal)
    with pytest.raises(ValueError, match="obstacles"):
        generate_map(10, 10, obstacles=0.9)


def test_frontier_bfs_matches_the_worlds_bfs_and_stops_at_the_limit() -> None:
    for world in (load_world("rooms_with_corridor"), generate_map(40, 40, obstacles=0.25, seed=2)):
        np.testing.assert_array_equal(bfs_distances(~world.blocked, [world.goal]), world.distances_to())
    near = bfs_distances(np.ones((21, 21), bool), [(10, 10)], limit=3)
    assert np.isfinite(near).sum() == 2 * 3 * 3 + 2 * 3 + 1 and np.nanmax(near[np.isfinite(near)]) == 3


def test_waypoints_are_every_cell_within_the_radius_with_valid_paths() -> None:
    world = generate_map(41, 41, obstacles=0.0, seed=0)
    planner = WaypointPlanner(world, 5)
    wps = planner.candidates((20, 20))
    assert wps.n_actions == 2 * 5 * 5 + 2 * 5  # the open-floor diamond, the origin excluded
    for i in range(wps.n_actions):
        path = wps.path(i)
        assert len(path) - 1 == wps.path_lengths[i] and path[0] == (20, 20) and path[-1] == tuple(wps.cells[i])
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(path, path[1:]))
    best = int(np.argmin(wps.values))
    assert wps.path_lengths[best] == 5 and wps.costs[best] == planner.cost_to_go[20, 20]  # farthest on a shortest route


def test_macro_action_search_finds_the_true_minimum_at_the_stated_rate() -> None:
    """H3: >= 99% of decisions find the minimum value.  200 seeded decisions at N_a ~ 75-220
    (median 160, dense path) and ~ 280-1190 (median 820, subspace path): if the true rate were 0.99, 7 or more failures in
    200 would have probability 0.0045, so we require at most 6 (found >= 0.97) per radius."""
    world = generate_map(128, 128, obstacles=0.2, seed=11)
    rng = np.random.default_rng(17)
    rows = decision_sweep(world, [10], rng, decisions=200, method="dense")
    rows += decision_sweep(world, [25], rng, decisions=200, method="subspace")
    for r in rows:
        assert r.decisions >= 199 and r.decisions - r.found <= 6, r
        assert r.success_low > 0.95


def test_queries_per_decision_scale_as_sqrt_n_within_the_stated_factor() -> None:
    """H1: Durr-Hoyer spends its budget, 22.5 sqrt(N) <= queries <= 29 sqrt(N) for N >= 100,
    and the log-log slope from N ~ 10^2 to ~10^4 is within 0.40..0.55 (sqrt: 0.5)."""
    world = generate_map(160, 160, obstacles=0.0, seed=0)
    planner = {r: WaypointPlanner(world, r) for r in (7, 70)}
    rng = np.random.default_rng(3)
    points = []
    for p in planner.values():
        for cell in [(80, 80), (75, 90), (90, 72)]:
            d = p.decide(cell, rng)
            assert d.oracle_queries == durr_hoyer_budget(d.n_actions) == d.budget
            assert 22.5 <= d.oracle_queries / math.sqrt(d.n_actions) <= 29.0
            assert d.queries_to_last_improvement < d.classical_comparisons
            points.append((d.n_actions, d.oracle_queries))
    small = [p for p in points if p[0] < 1000]
    big = [p for p in points if p[0] > 5000]
    slope = (math.log(big[0][1]) - math.log(small[0][1])) / (math.log(big[0][0]) - math.log(small[0][0]))
    assert 0.40 <= slope <= 0.55


def test_crossover_brackets_the_budget_formula() -> None:
    assert budget_crossover() == 741
    assert durr_hoyer_budget(741) <= 740 and durr_hoyer_budget(740) > 739
    world = generate_map(120, 120, obstacles=0.0, seed=0)
    rows = decision_sweep(world, [12, 16, 20, 24], np.random.default_rng(5), decisions=8)
    cross = measured_crossover(rows)
    assert cross.measured is not None and 600 <= cross.measured <= 900
    # the mean budget spent is the budget formula averaged: it sits within a Jensen gap of it
    assert abs(cross.measured - cross.budget) / cross.budget < 0.1
    # Durr-Hoyer's expected-queries bound (half the budget) crosses N_a - 1 far earlier
    assert cross.expected == 202 and durr_hoyer_expected(202) <= 201 < durr_hoyer_expected(201) + 1
    assert cross.last_improvement is None  # below N_a - 1 at every radius swept: it crosses earlier


def test_route_reaches_the_goal_optimally_and_counts_both_costs() -> None:
    world = generate_map(96, 96, obstacles=0.2, seed=4)
    planner = WaypointPlanner(world, 8)
    route = waypoint_route(planner, world.start, np.random.default_rng(0))
    assert route.reached and route.wrong_decisions == 0
    assert route.moves == route.optimal_moves == world.optimal_moves()
    assert math.ceil(route.optimal_moves / 8) <= route.decisions <= route.optimal_moves // 4
    assert route.classical_comparisons == round(route.decisions * (route.mean_actions - 1))
    assert route.oracle_queries > route.classical_comparisons  # N_a ~ 100 < 741: Grover does not pay yet


def test_cli_prints_both_tables_and_refuses_to_overwrite_a_plot(tmp_path: Path) -> None:
    args = ["experiment", "grover-navigate", "--size", "40", "--radii", "3", "8", "--decisions", "5"]
    args += ["--route-size", "24", "--route-radii", "1", "6", "--seeds", "2"]
    out = run_cli(*args)
    assert out.returncode == 0, out.stderr
    assert "crossover N_a: budget (p >= 1/2) 741" in out.stdout and "expected-queries bound 202" in out.stdout
    assert "routes start -> goal" in out.stdout and " 2/2 " in out.stdout
    existing = tmp_path / "mine.png"
    existing.write_bytes(b"not a plot")
    refused = run_cli(*args, "--plot", str(existing))
    assert refused.returncode == 2 and "not overwriting" in refused.stderr
    assert existing.read_bytes() == b"not a plot"


def test_a_navigate_task_with_waypoint_actions_arrives_and_spends_fewer_queries_than_a_classical_scan() -> None:
    """The task mode on the qubot's runtime (no network): hundreds of waypoints per
    decision, so Durr-Hoyer's ~sqrt(N_a) queries beat the N_a - 1 comparisons."""
    from qubot_fleet.contract.messages import FINAL_STATES
    from qubot_fleet.robot.mqcu import Qubot
    from qubot_fleet.robot.runtime import QubotRuntime
    from qubot_fleet.tasks.params import NavigateParams

    world = generate_map(80, 80, obstacles=0.1, seed=3)
    robot = Qubot(world, world.start, seed=1)
    rt = QubotRuntime("q01", robot)
    assert rt.assign("n1", NavigateParams(goal=world.goal, actions="waypoints", radius=32), 1).accepted
    events = []
    for _ in range(2000):
        rt.tick()
        events += rt.drain_events()
        if events and events[-1].event in FINAL_STATES:
            break
    assert events[-1].event == "completed", events[-1].error
    res = events[-1].result
    optimum = int(world.distances_to(world.goal)[world.start])
    assert res["actions"] == "waypoints" and tuple(res["cell"]) == world.goal
    # each decision finds the true minimum with probability >= 0.9 or so; a miss costs at
    # most 2 R moves, and there are only a few decisions on this route
    assert optimum <= res["moves"] <= optimum + 2 * 32
    assert 0 < res["oracle_queries"] < res["classical_queries"]


def test_the_quick_preset_runs_in_seconds_and_brackets_the_budget_crossover() -> None:
    import time

    t0 = time.process_time()
    out = run_cli("experiment", "grover-navigate", "--preset", "quick")
    took = time.process_time() - t0
    assert out.returncode == 0, out.stderr
    assert took < 30, f"{took:.1f} s of CPU"  # 2.7 s measured; the goal is under 30 s of wall time
    assert "budget (p >= 1/2) 741 (the sweep's mean budget spent: " in out.stdout
    assert "not bracketed" not in out.stdout.split("until the last")[0]
