"""Who stood where, and when: exact cell intervals from the qubots' states, and the
conflicts and waits they prove or disprove.

Why from states and not from plans: a recording is the fleet's own account, and the
rules ("no two qubots in one cell at once", "a qubot enters a cell only after the
previous holder has left it", "no two qubots swap cells") are about where qubots were,
whatever anyone planned. The input is plain values (an `Observation` per state, in any
order); the caller reads them from wherever they are kept.

The rules of reading, in order:

* An incarnation is one process of a qubot: one `boot_ns`. A state without `boot_ns`
  (recordings older than contract v4) starts a new incarnation when its `seq` is below
  the highest seen so far *and* its `stamp_ns` is later than every stamp seen so far (a
  restart counts from 0 again; an out-of-order state is older, not newer).
* Within an incarnation states are put in `seq` order; a repeated `seq` is a duplicate
  and only its first copy counts.
* A cell's interval is [enter, leave): it starts at the `moved_ns` of the state that
  first shows the cell and ends at the `moved_ns` of the first later state that shows
  another cell. A state without `moved_ns` falls back to its `stamp_ns`, and the result
  says it is approximate (the move happened at most one state period earlier).
* A qubot that goes offline or stops sending keeps its last cell: the interval stays
  open until its next incarnation reports (ending at that report's entry time) or, with
  no later incarnation, until the end of the recording. An incarnation that resumes at
  the cell the last one held continues that interval. An operator's clear (given to
  `occupancy` by the caller) ends a silent qubot's interval at the clear.
"""

from __future__ import annotations

from bisect import bisect_left
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Literal

Cell = tuple[int, int]

STATE_PERIOD_NS = 1_000_000_000  # the contract's slowest state rate (>= 1 Hz): the swap window's default
SILENT_NS = STATE_PERIOD_NS  # a qubot with no state for this long is silent (so an operator may clear its cell)


@dataclass(frozen=True)
class Observation:
    """One QubotState, as plain values."""

    qubot: str
    seq: int
    stamp_ns: int
    cell: Cell
    boot_ns: int | None = None
    moved_ns: int | None = None
    status: str = "idle"
    waiting_for: str | None = None
    wait_cell: Cell | None = None
    waited_ms: int = 0


@dataclass(frozen=True)
class Interval:
    """`qubot` held `cell` over [enter_ns, leave_ns). `open`: still held when the recording
    ended (or when its process died, until the next one reported); `approximate`: a time
    came from `stamp_ns` instead of `moved_ns`."""

    qubot: str
    cell: Cell
    enter_ns: int
    leave_ns: int
    incarnation: int
    states: int
    open: bool = False
    approximate: bool = False
    offline: bool = False  # the last state that showed it said `offline`
    cleared: bool = False  # ended by an operator's clear while the qubot was silent

    @property
    def held_ns(self) -> int:
        return self.leave_ns - self.enter_ns


@dataclass(frozen=True)
class Move:
    """`qubot` left `src` and entered `dst` at `at_ns` (within one incarnation)."""

    qubot: str
    src: Cell
    dst: Cell
    at_ns: int

    @property
    def steps(self) -> int:
        return abs(self.src[0] - self.dst[0]) + abs(self.src[1] - self.dst[1])


@dataclass(frozen=True)
class VertexConflict:
    """Two qubots on one cell. `overlap`: both held it over [start_ns, end_ns); `instant`:
    `second` entered at the very instant `first` left (start_ns == end_ns), which breaks
    "enter only after the previous holder has left"."""

    kind: Literal["overlap", "instant"]
    cell: Cell
    first: str
    second: str
    start_ns: int
    end_ns: int


@dataclass(frozen=True)
class Swap:
    """`a` moved a_cell -> b_cell at a_ns while `b` moved b_cell -> a_cell at b_ns."""

    a: str
    b: str
    a_cell: Cell
    b_cell: Cell
    a_ns: int
    b_ns: int


@dataclass(frozen=True)
class Wait:
    """`qubot` waited for `waiting_for` to leave `cell` over [start_ns, end_ns).
    `open`: still waiting at its last state (the end is that state's time)."""

    qubot: str
    waiting_for: str | None
    cell: Cell | None
    start_ns: int
    end_ns: int
    open: bool = False

    @property
    def waited_ns(self) -> int:
        return self.end_ns - self.start_ns


@dataclass(frozen=True)
class Occupancy:
    """Every qubot's intervals and moves, and what the reading had to work around."""

    intervals: list[Interval]
    moves: list[Move]
    end_ns: int
    approximate: bool
    duplicates: int
    incarnations: dict[str, int]
    states: dict[str, int]
    jumps: int  # moves of more than one step: a state between them was not recorded
    unseen_returns: int = 0  # a later moved_ns on the same cell: it left and came back unseen


@dataclass
class _Incarnation:
    boot_ns: int | None
    by_seq: dict[int, Observation] = field(default_factory=dict)
    max_seq: int = -1
    max_stamp: int = -1


def _entry(obs: Observation) -> int:
    return obs.moved_ns if obs.moved_ns is not None else obs.stamp_ns


def _incarnations(states: list[Observation]) -> tuple[list[list[Observation]], int]:
    """One qubot's states (in arrival order) as incarnations, each in seq order; duplicates."""
    incs: list[_Incarnation] = []
    by_boot: dict[int, _Incarnation] = {}
    duplicates = 0
    for obs in states:
        if obs.boot_ns is not None:
            inc = by_boot.get(obs.boot_ns)
            if inc is None:
                inc = by_boot[obs.boot_ns] = _Incarnation(obs.boot_ns)
                incs.append(inc)
        else:
            last = next((i for i in reversed(incs) if i.boot_ns is None), None)
            restart = last is not None and obs.seq < last.max_seq and obs.stamp_ns > last.max_stamp
            if last is None or restart:
                last = _Incarnation(None)
                incs.append(last)
            inc = last
        if obs.seq in inc.by_seq:
            duplicates += 1
            continue
        inc.by_seq[obs.seq] = obs
        inc.max_seq = max(inc.max_seq, obs.seq)
        inc.max_stamp = max(inc.max_stamp, obs.stamp_ns)

    def order(inc: _Incarnation) -> int:
        return inc.boot_ns if inc.boot_ns is not None else min(o.stamp_ns for o in inc.by_seq.values())

    ordered = sorted(incs, key=order)
    return [[inc.by_seq[s] for s in sorted(inc.by_seq)] for inc in ordered], duplicates


def _clear_between(clears: list[int], after: int, before: int) -> int | None:
    """The first clear at or after `after` and before `before`, if any."""
    i = bisect_left(clears, after)
    return clears[i] if i < len(clears) and clears[i] < before else None


def occupancy(
    observations: Iterable[Observation], end_ns: int | None = None, cleared: Mapping[str, Iterable[int]] | None = None
) -> Occupancy:
    """Every qubot's cell intervals. `end_ns` is the end of the recording (open intervals
    end there); by default the latest time any state mentions. `cleared`: the times an
    operator cleared a qubot's cell; a clear ends the interval of a qubot silent by then
    (no state for `SILENT_NS` before it), and its next state opens a new one no earlier
    than the clear. A clear of a qubot that is still reporting changes nothing."""
    clears = {q: sorted(ts) for q, ts in (cleared or {}).items()}
    per_qubot: dict[str, list[Observation]] = defaultdict(list)
    latest = 0
    for obs in observations:
        per_qubot[obs.qubot].append(obs)
        latest = max(latest, obs.stamp_ns, obs.moved_ns or 0)
    end = max(latest, end_ns or 0)
    intervals: list[Interval] = []
    moves: list[Move] = []
    duplicates = jumps = unseen = 0
    approximate = False
    incarnations: dict[str, int] = {}
    counts: dict[str, int] = {}
    for qubot in sorted(per_qubot):
        incs, dup = _incarnations(per_qubot[qubot])
        duplicates += dup
        incarnations[qubot] = len(incs)
        counts[qubot] = sum(len(i) for i in incs)
        cur: Observation | None = None  # the state that opened the current interval
        last: Observation | None = None  # the latest state on it
        enter = opened_in = n = floor = 0  # floor: a cell cleared at `floor` is entered no earlier
        approx = False
        mine = clears.get(qubot, [])
        for k, inc in enumerate(incs):
            for j, obs in enumerate(inc):
                approximate = approximate or obs.moved_ns is None
                gone = _clear_between(mine, last.stamp_ns + SILENT_NS, obs.stamp_ns) if mine and last else None
                if cur is not None and last is not None and gone is not None:
                    at = max(gone, enter)
                    offline = last.status == "offline"
                    intervals.append(Interval(qubot, cur.cell, enter, at, opened_in, n, False, approx, offline, True))
                    cur, last, floor = None, None, at
                if cur is not None and last is not None and obs.cell == cur.cell:
                    if j and last.moved_ns is not None and obs.moved_ns is not None and obs.moved_ns > last.moved_ns:
                        unseen += 1
                    n += 1
                    last = obs
                    continue
                at = max(_entry(obs), floor)
                if cur is not None and last is not None:
                    at = max(at, enter)  # a clock that stepped back never makes a negative interval
                    approx = approx or obs.moved_ns is None
                    offline = last.status == "offline"
                    intervals.append(Interval(qubot, cur.cell, enter, at, opened_in, n, False, approx, offline))
                    if j > 0:  # a move inside one process; a new process's first cell is a relocation
                        moves.append(Move(qubot, cur.cell, obs.cell, at))
                        jumps += moves[-1].steps > 1
                cur, last, enter, opened_in, n, approx = obs, obs, at, k, 1, obs.moved_ns is None
        if cur is not None and last is not None:
            offline = last.status == "offline"
            gone = _clear_between(mine, last.stamp_ns + SILENT_NS, end + 1) if mine else None
            leave = max(gone if gone is not None else end, enter)
            cut = gone is not None
            intervals.append(Interval(qubot, cur.cell, enter, leave, opened_in, n, not cut, approx, offline, cut))
    return Occupancy(intervals, moves, end, approximate, duplicates, incarnations, counts, jumps, unseen)


def vertex_conflicts(intervals: Iterable[Interval]) -> list[VertexConflict]:
    """Every pair of different qubots whose intervals on one cell overlap or touch.

    Touching ([a, t) and [t, b)) is the `instant` kind: the follower entered at the
    instant the holder left, with no time between, which the following rule forbids."""
    by_cell: dict[Cell, list[Interval]] = defaultdict(list)
    for iv in intervals:
        by_cell[iv.cell].append(iv)
    out: list[VertexConflict] = []
    for cell, ivs in by_cell.items():
        ivs.sort(key=lambda iv: (iv.enter_ns, iv.leave_ns))
        active: list[Interval] = []
        for iv in ivs:
            active = [a for a in active if a.leave_ns >= iv.enter_ns]
            for a in active:
                if a.qubot == iv.qubot:
                    continue
                if a.leave_ns == iv.enter_ns:
                    if iv.enter_ns == iv.leave_ns and a.enter_ns == a.leave_ns:
                        continue  # two empty intervals: nobody was there
                    out.append(VertexConflict("instant", cell, a.qubot, iv.qubot, iv.enter_ns, iv.enter_ns))
                else:
                    end = min(a.leave_ns, iv.leave_ns)
                    if end > iv.enter_ns:
                        out.append(VertexConflict("overlap", cell, a.qubot, iv.qubot, iv.enter_ns, end))
            active.append(iv)
    out.sort(key=lambda c: (c.start_ns, c.cell, c.first, c.second))
    return out


def swaps(moves: Iterable[Move], window_ns: int = STATE_PERIOD_NS) -> list[Swap]:
    """Every pair of opposite moves between two cells, by different qubots, no more than
    `window_ns` apart: A moved a -> b at tA and B moved b -> a at tB with |tA - tB| <=
    window_ns. At tA == tB the two passed through each other at one instant; within the
    window they crossed on the edge between the cells while moving (a qubot crosses a
    cell in about one state period), and with `stamp_ns`-only times (older recordings)
    the window absorbs how late each move was reported. Each pair is reported once."""
    by_edge: dict[tuple[Cell, Cell], list[Move]] = defaultdict(list)
    for mv in moves:
        by_edge[(mv.src, mv.dst)].append(mv)
    for ms in by_edge.values():
        ms.sort(key=lambda mv: mv.at_ns)
    out: list[Swap] = []
    for (src, dst), ms in by_edge.items():
        if src > dst:  # each unordered pair of cells once
            continue
        back = by_edge.get((dst, src), [])
        times = [mv.at_ns for mv in back]
        for mv in ms:
            i = bisect_left(times, mv.at_ns - window_ns)
            while i < len(back) and back[i].at_ns <= mv.at_ns + window_ns:
                other = back[i]
                if other.qubot != mv.qubot:
                    out.append(Swap(mv.qubot, other.qubot, src, dst, mv.at_ns, other.at_ns))
                i += 1
    out.sort(key=lambda s: (min(s.a_ns, s.b_ns), s.a, s.b))
    return out


def waits(observations: Iterable[Observation]) -> list[Wait]:
    """Wait episodes from the traffic view: consecutive states of one incarnation that
    wait for the same cell held by the same qubot are one episode.

    It starts at the first such state's `stamp_ns - waited_ms` (the qubot's own account
    of when it began waiting) and ends when the next state of that incarnation no longer
    waits: at that state's `moved_ns` when it entered the awaited cell (exact), at its
    `stamp_ns` otherwise (at most one state period late). Still waiting at its last
    state: the episode is open and ends there."""
    per_qubot: dict[str, list[Observation]] = defaultdict(list)
    for obs in observations:
        per_qubot[obs.qubot].append(obs)
    out: list[Wait] = []
    for qubot in sorted(per_qubot):
        incs, _dup = _incarnations(per_qubot[qubot])
        for inc in incs:
            start: Observation | None = None
            last: Observation | None = None
            for obs in inc:
                waiting = obs.waiting_for is not None or obs.wait_cell is not None
                if start is not None and last is not None:
                    same = waiting and (obs.waiting_for, obs.wait_cell) == (start.waiting_for, start.wait_cell)
                    if same:
                        last = obs
                        continue
                    entered = obs.cell == start.wait_cell and obs.moved_ns is not None
                    end = obs.moved_ns if entered and obs.moved_ns is not None else obs.stamp_ns
                    out.append(_wait(start, end, False))
                    start = last = None
                if waiting:
                    start = last = obs
            if start is not None and last is not None:
                out.append(_wait(start, last.stamp_ns, True))
    out.sort(key=lambda w: (w.start_ns, w.qubot))
    return out


def _wait(first: Observation, end_ns: int, still: bool) -> Wait:
    begin = first.stamp_ns - first.waited_ms * 1_000_000
    return Wait(first.qubot, first.waiting_for, first.wait_cell, begin, max(end_ns, begin), still)


@dataclass(frozen=True)
class TrafficCheck:
    """The verdict on one set of states: intervals, conflicts, swaps, waits."""

    occupancy: Occupancy
    conflicts: list[VertexConflict]
    swaps: list[Swap]
    waits: list[Wait]
    window_ns: int

    @property
    def ok(self) -> bool:
        return not self.conflicts and not self.swaps


def check(
    observations: Iterable[Observation],
    end_ns: int | None = None,
    window_ns: int = STATE_PERIOD_NS,
    cleared: Mapping[str, Iterable[int]] | None = None,
) -> TrafficCheck:
    """Intervals, vertex conflicts, swaps and waits of one recording's states."""
    obs = list(observations)
    occ = occupancy(obs, end_ns, cleared)
    # With exact move times two qubots that swap move at one instant (any gap between the
    # moves is a vertex conflict already); two opposite moves 0.6 s apart are qubots that
    # passed each other through a third cell. Only reported times need the window.
    window = window_ns if occ.approximate else 0
    return TrafficCheck(occ, vertex_conflicts(occ.intervals), swaps(occ.moves, window), waits(obs), window)
