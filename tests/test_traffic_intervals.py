"""Cell intervals, vertex conflicts, swaps and waits read from qubot states (pure)."""

from __future__ import annotations

import random

from qubot_fleet.traffic.intervals import Observation, check, occupancy, swaps, vertex_conflicts, waits

S = 1_000_000_000
MS = 1_000_000
T0 = 1_800_000_000 * S
BOOT = T0 - 10 * S


def walk(
    qubot: str,
    cells: list[tuple[int, int]],
    moved: list[float],
    *,
    boot: int | None = BOOT,
    seq0: int = 0,
    period: float = 1.0,
    until: float | None = None,
    exact: bool = True,
) -> list[Observation]:
    """A qubot's states: one the moment it enters each cell (at moved[i] s) and one per
    `period` between moves, until `until` (default: the last move)."""
    out: list[Observation] = []
    seq = seq0
    end = moved[-1] if until is None else until
    for i, (cell, at) in enumerate(zip(cells, moved)):
        nxt = moved[i + 1] if i + 1 < len(moved) else end + 1e-9
        t = at
        while t < nxt and t <= end:
            out.append(Observation(qubot, seq, T0 + int(t * S), cell, boot, T0 + int(at * S) if exact else None))
            seq += 1
            t += period
    return out


def test_one_qubot_has_exact_intervals_from_moved_ns() -> None:
    occ = occupancy(walk("q01", [(0, 0), (0, 1), (0, 2)], [0.0, 2.5, 4.25]), end_ns=T0 + 10 * S)
    ivs = [(iv.cell, iv.enter_ns - T0, iv.leave_ns - T0, iv.open) for iv in occ.intervals]
    assert ivs == [
        ((0, 0), 0, 2_500 * MS, False),
        ((0, 1), 2_500 * MS, 4_250 * MS, False),
        ((0, 2), 4_250 * MS, 10 * S, True),
    ]
    assert not occ.approximate and [mv.at_ns - T0 for mv in occ.moves] == [2_500 * MS, 4_250 * MS]


def test_overlap_on_one_cell_is_a_vertex_conflict() -> None:
    a = walk("q01", [(0, 0), (0, 1)], [0.0, 3.0], until=6.0)
    b = walk("q02", [(1, 1), (0, 1), (0, 2)], [0.0, 4.0, 5.0], until=6.0)
    result = check(a + b, end_ns=T0 + 6 * S)
    assert [(c.kind, c.cell, c.first, c.second) for c in result.conflicts] == [("overlap", (0, 1), "q01", "q02")]
    c = result.conflicts[0]
    assert (c.start_ns - T0, c.end_ns - T0) == (4 * S, 5 * S)
    assert not result.ok


def test_following_with_time_between_is_clean_and_at_the_same_instant_is_not() -> None:
    lead = walk("q01", [(0, 1), (0, 2)], [0.0, 3.0], until=8.0)
    later = walk("q02", [(0, 0), (0, 1)], [0.0, 3.2], until=8.0)
    assert check(lead + later).ok  # entered 200 ms after the holder left
    same = walk("q02", [(0, 0), (0, 1)], [0.0, 3.0], until=8.0)
    result = check(lead + same)
    assert [(c.kind, c.cell, c.first, c.second) for c in result.conflicts] == [("instant", (0, 1), "q01", "q02")]
    assert result.conflicts[0].start_ns == result.conflicts[0].end_ns == T0 + 3 * S


def test_a_swap_is_found_at_one_instant_and_within_the_window_only() -> None:
    cases = [(0.0, 1.0, True, 1), (0.6, 1.0, True, 0), (0.6, 1.0, False, 1), (1.5, 1.0, False, 0), (0.6, 0.5, False, 0)]
    for apart, window, exact, expected in cases:  # the window is for states without move times only
        a = walk("q01", [(0, 0), (0, 1)], [0.0, 2.0], until=5.0, exact=exact)
        b = walk("q02", [(0, 1), (0, 0)], [0.0, 2.0 + apart], until=5.0, exact=exact)
        result = check(a + b, window_ns=int(window * S))
        assert len(result.swaps) == expected, (apart, window, exact)
        if expected:
            s = result.swaps[0]
            assert {s.a, s.b} == {"q01", "q02"} and {s.a_cell, s.b_cell} == {(0, 0), (0, 1)}
        assert result.conflicts  # a swap is always a conflict on a cell as well


def test_moves_in_one_direction_are_never_a_swap() -> None:
    a = walk("q01", [(0, 0), (0, 1)], [0.0, 2.0], until=5.0)
    b = walk("q02", [(0, 0), (0, 1)], [2.5, 2.9], until=5.0)
    assert swaps(occupancy(a + b).moves) == []


def test_a_killed_qubot_holds_its_cell_to_the_end() -> None:
    dead = walk("q01", [(0, 0), (2, 2)], [0.0, 1.0], until=2.0)  # then silence: SIGKILLed
    passer = walk("q02", [(2, 1), (2, 2), (2, 3)], [0.0, 30.0, 31.0], until=40.0)
    occ = occupancy(dead + passer, end_ns=T0 + 40 * S)
    held = [iv for iv in occ.intervals if iv.qubot == "q01"][-1]
    assert held.cell == (2, 2) and held.open and held.leave_ns == T0 + 40 * S
    conflicts = vertex_conflicts(occ.intervals)
    assert [(c.cell, c.first, c.second) for c in conflicts] == [((2, 2), "q01", "q02")]


def test_a_restart_at_the_same_cell_continues_the_interval_and_elsewhere_ends_it() -> None:
    first = walk("q01", [(0, 0), (1, 1)], [0.0, 1.0], until=3.0)
    again = walk("q01", [(1, 1)], [20.0], boot=BOOT + 20 * S, until=25.0)
    occ = occupancy(first + again, end_ns=T0 + 25 * S)
    on = [iv for iv in occ.intervals if iv.cell == (1, 1)]
    assert len(on) == 1 and on[0].enter_ns == T0 + S and on[0].leave_ns == T0 + 25 * S
    assert occ.incarnations["q01"] == 2 and len(occ.moves) == 1
    moved = walk("q01", [(4, 4)], [20.0], boot=BOOT + 20 * S, until=25.0)
    occ = occupancy(first + moved, end_ns=T0 + 25 * S)
    old = next(iv for iv in occ.intervals if iv.cell == (1, 1))
    assert old.leave_ns == T0 + 20 * S  # held through the silence until the new process reported
    assert len(occ.moves) == 1  # the new process's first cell is not a move


def test_v3_states_without_moved_ns_fall_back_to_stamps_and_say_so() -> None:
    a = walk("q01", [(0, 0), (0, 1)], [0.0, 2.0], until=4.0, boot=None, exact=False)
    occ = occupancy(a)
    assert occ.approximate and all(iv.approximate for iv in occ.intervals)
    assert occ.intervals[0].leave_ns == T0 + 2 * S
    restart = walk("q01", [(0, 1)], [10.0], boot=None, until=12.0, exact=False)  # seq from 0 again, later stamps
    assert occupancy(a + restart).incarnations["q01"] == 2


def test_duplicates_and_out_of_order_states_change_nothing() -> None:
    a = walk("q01", [(0, 0), (0, 1), (1, 1), (1, 2)], [0.0, 1.5, 3.0, 4.5], until=7.0)
    b = walk("q02", [(3, 3), (1, 1)], [0.0, 3.5], until=7.0)
    clean = check(a + b, end_ns=T0 + 7 * S)
    rng = random.Random(7)
    noisy = a + b + rng.sample(a + b, 8)  # eight states delivered twice
    rng.shuffle(noisy)
    result = check(noisy, end_ns=T0 + 7 * S)
    assert result.occupancy.duplicates == 8
    assert result.occupancy.intervals == clean.occupancy.intervals and result.conflicts == clean.conflicts
    assert [(c.cell, c.first, c.second) for c in result.conflicts] == [((1, 1), "q01", "q02")]
    v3 = [Observation(o.qubot, o.seq, o.stamp_ns, o.cell) for o in a]  # no boot_ns: out of order is not a restart
    mixed = v3 + [v3[2], v3[0]]
    rng.shuffle(mixed)
    assert occupancy(mixed).incarnations["q01"] == 1 and occupancy(mixed).duplicates == 2


def test_waits_are_episodes_with_who_where_and_how_long() -> None:
    def state(
        seq: int, t: float, cell: tuple[int, int], waiting: str | None, waited: int = 0, moved: float = 0.0
    ) -> Observation:
        return Observation(
            "q02",
            seq,
            T0 + int(t * S),
            cell,
            BOOT,
            T0 + int(moved * S),
            "busy",
            waiting,
            (0, 1) if waiting else None,
            waited,
        )

    states = [
        state(0, 0.0, (0, 0), None),
        state(1, 1.0, (0, 0), "q01", 400),  # began waiting at 0.6 s
        state(2, 2.0, (0, 0), "q01", 1400),
        state(3, 2.7, (0, 1), None, moved=2.7),  # entered the cell it waited for
        state(4, 3.0, (0, 1), "q03", 0),  # waits again, for another qubot: a new episode, still open
    ]
    found = waits(reversed(states))
    assert [(w.qubot, w.waiting_for, w.cell, w.open) for w in found] == [
        ("q02", "q01", (0, 1), False),
        ("q02", "q03", (0, 1), True),
    ]
    assert found[0].start_ns == T0 + 600 * MS and found[0].end_ns == T0 + 2_700 * MS


def test_an_operators_clear_frees_a_dead_qubots_cell_and_not_a_live_ones() -> None:
    dead = walk("q01", [(0, 0), (2, 2)], [0.0, 1.0], until=2.0)
    passer = walk("q02", [(2, 1), (2, 2), (2, 3)], [0.0, 30.0, 31.0], until=40.0)
    cleared = {"q01": [T0 + 20 * S]}
    result = check(dead + passer, end_ns=T0 + 40 * S, cleared=cleared)
    held = [iv for iv in result.occupancy.intervals if iv.qubot == "q01"][-1]
    assert held.cleared and not held.open and held.leave_ns == T0 + 20 * S
    assert result.ok  # entered 10 s after the clear
    early = walk("q02", [(2, 1), (2, 2)], [0.0, 15.0], until=40.0)
    assert [c.second for c in check(dead + early, end_ns=T0 + 40 * S, cleared=cleared).conflicts] == ["q02"]
    alive = walk("q01", [(0, 0), (2, 2)], [0.0, 1.0], until=40.0)  # still reporting: the clear changes nothing
    live = check(alive + passer, end_ns=T0 + 40 * S, cleared=cleared)
    assert [c.cell for c in live.conflicts] == [(2, 2)]
    assert live.occupancy.intervals == check(alive + passer, end_ns=T0 + 40 * S).occupancy.intervals
    back = walk("q01", [(2, 2)], [25.0], boot=BOOT + 25 * S, until=40.0)  # a new process back on the cleared cell
    on = [iv for iv in occupancy(dead + back, T0 + 40 * S, cleared).intervals if iv.cell == (2, 2)]
    assert [(iv.enter_ns - T0, iv.leave_ns - T0) for iv in on] == [(1 * S, 20 * S), (25 * S, 40 * S)]


def test_gaps_in_the_states_are_counted_not_hidden() -> None:
    states = [
        Observation("q01", 0, T0, (0, 0), BOOT, T0),
        Observation("q01", 1, T0 + S, (0, 0), BOOT, T0),
        Observation("q01", 2, T0 + 3 * S, (0, 0), BOOT, T0 + 2 * S),  # moved_ns changed: away and back, unseen
        Observation("q01", 3, T0 + 4 * S, (0, 2), BOOT, T0 + 4 * S),  # two cells at once: one state lost
    ]
    occ = occupancy(states)
    assert (occ.unseen_returns, occ.jumps) == (1, 1)
    assert occupancy(states[:2]).unseen_returns == 0 and occupancy(states[:3]).jumps == 0
