"""traffic.conflicts: planted vertex, swap and following conflicts are found, counted
once each, and told apart; paths that only look close are clean."""

from __future__ import annotations

from qubot_fleet.traffic.conflicts import find_conflicts, step_conflicts


def test_clean_paths_have_no_conflict() -> None:
    paths = [[(0, 0), (0, 1), (0, 2)], [(1, 0), (1, 1), (1, 2)]]
    c = find_conflicts(paths)
    assert (c.vertex, c.swap, c.following) == (0, 0, 0)
    assert c.found == ()


def test_vertex_conflict_is_found_with_its_tick_cell_and_agents() -> None:
    paths = [[(0, 0), (0, 1), (0, 2)], [(1, 2), (0, 2), (0, 2)]]  # both on (0, 2) at t = 2
    c = find_conflicts(paths)
    assert c.vertex == 1 and c.swap == 0
    (v,) = [x for x in c.found if x.kind == "vertex"]
    assert (v.t, v.agents, v.cells) == (2, (0, 1), ((0, 2),))


def test_an_ended_path_stays_on_its_last_cell() -> None:
    # agent 1's path ends at t = 1 on (0, 2); agent 0 arrives there at t = 2
    c = find_conflicts([[(0, 0), (0, 1), (0, 2)], [(1, 2), (0, 2)]])
    assert c.vertex == 1
    assert c.found[0].t == 2


def test_three_agents_in_one_cell_are_three_pairs() -> None:
    c = step_conflicts([(0, 0), (0, 2), (1, 1)], [(0, 1), (0, 1), (0, 1)])
    assert c.vertex == 3


def test_swap_is_one_edge_conflict_and_not_following() -> None:
    c = find_conflicts([[(0, 0), (0, 1)], [(0, 1), (0, 0)]])
    assert (c.vertex, c.swap, c.following) == (0, 1, 0)
    (s,) = c.found
    assert s.kind == "swap" and s.agents == (0, 1) and s.cells == ((0, 0), (0, 1))


def test_following_is_counted_on_its_own() -> None:
    # a chain: agent 1 enters (0, 1) as agent 0 leaves it for (0, 2)
    c = find_conflicts([[(0, 1), (0, 2)], [(0, 0), (0, 1)]])
    assert (c.vertex, c.swap, c.following) == (0, 0, 1)
    (f,) = c.found
    assert f.kind == "following" and f.agents == (1, 0) and f.cells == ((0, 1),)
    assert c.classic == 0


def test_entering_a_cell_whose_holder_stays_is_vertex_not_following() -> None:
    c = step_conflicts([(0, 1), (0, 0)], [(0, 1), (0, 1)])
    assert (c.vertex, c.swap, c.following) == (1, 0, 0)


def test_a_rotating_cycle_is_following_for_each_agent() -> None:
    cycle = [(0, 0), (0, 1), (1, 1), (1, 0)]
    after = cycle[1:] + cycle[:1]
    c = step_conflicts(cycle, after)
    assert (c.vertex, c.swap, c.following) == (0, 0, 4)


def test_keep_false_counts_the_same_without_the_list() -> None:
    before = [(0, 0), (0, 1), (2, 2), (3, 3)]
    after = [(0, 1), (0, 0), (2, 3), (2, 3)]
    kept, bare = step_conflicts(before, after), step_conflicts(before, after, keep=False)
    assert (kept.vertex, kept.swap, kept.following) == (bare.vertex, bare.swap, bare.following) == (1, 1, 0)
    assert bare.found == ()
