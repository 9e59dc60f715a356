"""`replay check`: a recording's qubot states read back as cell intervals, and the
traffic rules checked on them (vertex conflicts, swaps) with the waits beside.

Why lenient JSON and not the contract's models: a check must read recordings of older
and newer contract versions (a v3 state has no `moved_ns`; the intervals are then
approximate, and the report says so), and one bad state must cost one counted skip,
not the verdict. The rules themselves live in `traffic.intervals`; this module only
turns a file into its observations and the verdict into rows.

A file that was not finished (no footer) or was cut short is read as far as it goes
(the recording/ readers salvage every whole record): the verdict covers the states
read, and the report says how the file ended and what was lost. Refusing such a file
would leave no verdict exactly when one is wanted most (a mainframe killed mid-run
leaves a cut recording); a reader who needs the whole run sees `complete: false`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.recording.reader import ChannelInfo, Item, Recording
from qubot_fleet.traffic.intervals import STATE_PERIOD_NS, Cell, Interval, Observation, TrafficCheck, check

QUBOT_HEADERS = ("qubot", "runs", "states", "moves", "cells", "held s", "longest hold", "waits", "waited s", "silent s")
CONFLICT_HEADERS = ("kind", "cell", "first", "second", "at s", "for ms")
SWAP_HEADERS = ("qubots", "cells", "at s", "apart ms")
PAIR_HEADERS = ("waiter", "waits for", "waits", "total s", "max s")


def wants(channel: ChannelInfo) -> bool:
    """The channels that carry QubotStates, ours or a player's copy of them."""
    return channel.type_name == "QubotState" or channel.metadata.get("kind") == "qubot_state"


def _cell(value: Any) -> Cell | None:
    if isinstance(value, (list, tuple)) and len(value) == 2 and all(type(v) is int for v in value):
        return (value[0], value[1])
    return None


def _int(value: Any) -> int | None:
    return value if type(value) is int and value >= 0 else None


def observation(value: Any) -> Observation | str:
    """A state as an Observation, or why it cannot be one (a skip reason)."""
    if not isinstance(value, dict):
        return "not a JSON object"
    qubot, seq, stamp = value.get("id"), _int(value.get("seq")), _int(value.get("stamp_ns"))
    cell = _cell(value.get("cell"))
    if not isinstance(qubot, str) or not qubot:
        return "no id"
    if seq is None or stamp is None:
        return "no seq or stamp_ns"
    if cell is None:
        return "no cell"
    view = value.get("traffic")
    traffic: dict[str, Any] = view if isinstance(view, dict) else {}
    waiting_for = traffic.get("waiting_for")
    return Observation(
        qubot=qubot,
        seq=seq,
        stamp_ns=stamp,
        cell=cell,
        boot_ns=_int(value.get("boot_ns")),
        moved_ns=_int(value.get("moved_ns")),
        status=str(value.get("status", "")),
        waiting_for=waiting_for if isinstance(waiting_for, str) else None,
        wait_cell=_cell(traffic.get("wait_cell")),
        waited_ms=_int(traffic.get("waited_ms")) or 0,
    )


@dataclass(frozen=True)
class QubotSummary:
    qubot: str
    incarnations: int
    states: int
    moves: int
    cells: int
    held_ns: int
    longest_cell: Cell | None
    longest_ns: int
    waits: int
    waited_ns: int
    silent_ns: int = 0


@dataclass(frozen=True)
class WaitPair:
    qubot: str
    waiting_for: str
    waits: int
    total_ns: int
    max_ns: int


@dataclass
class CheckReport:
    """What `replay check` says about one file."""

    path: str
    verdict: TrafficCheck
    qubots: list[QubotSummary]
    pairs: list[WaitPair]
    skipped: Counter[str] = field(default_factory=Counter)
    file_state: str = "complete"
    file_note: str = ""
    lost: bool = False

    @property
    def ok(self) -> bool:
        return self.verdict.ok

    @property
    def origin_ns(self) -> int:
        ivs = self.verdict.occupancy.intervals
        return min((iv.enter_ns for iv in ivs), default=0)

    def wait_stats(self) -> dict[str, float | int]:
        done = [w.waited_ns for w in self.verdict.waits]
        return {
            "count": len(done),
            "mean_s": sum(done) / len(done) / 1e9 if done else 0.0,
            "max_s": max(done) / 1e9 if done else 0.0,
            "open": sum(w.open for w in self.verdict.waits),
        }

    def to_json(self) -> dict[str, Any]:
        v, occ = self.verdict, self.verdict.occupancy
        return {
            "file": self.path,
            "ok": self.ok,
            "complete": self.file_state == "complete",
            "file_state": self.file_state,
            "file_note": self.file_note,
            "lost": self.lost,
            "approximate": occ.approximate,
            "states": sum(occ.states.values()),
            "skipped": dict(self.skipped),
            "duplicates": occ.duplicates,
            "jumps": occ.jumps,
            "unseen_returns": occ.unseen_returns,
            "end_ns": occ.end_ns,
            "swap_window_ns": v.window_ns,
            "qubots": [vars(q) for q in self.qubots],
            "vertex_conflicts": [vars(c) for c in v.conflicts],
            "swaps": [vars(s) for s in v.swaps],
            "waits": {
                **self.wait_stats(),
                "pairs": [vars(p) for p in self.pairs],
                "episodes": [{**vars(w), "waited_ns": w.waited_ns} for w in v.waits],
            },
            "intervals": [vars(iv) for iv in occ.intervals],
        }


def summarise(path: str, verdict: TrafficCheck, last_seen: dict[str, int] | None = None) -> CheckReport:
    """Per-qubot rows and wait pairs; `last_seen` (each qubot's latest stamp) gives how
    long it had been silent when the file ended (a killed qubot stands out)."""
    occ = verdict.occupancy
    seen = last_seen or {}
    qubots = []
    by_qubot: dict[str, list[Interval]] = {}
    for iv in occ.intervals:
        by_qubot.setdefault(iv.qubot, []).append(iv)
    for qubot in sorted(occ.states):
        ivs = by_qubot.get(qubot, [])
        longest = max(ivs, key=lambda iv: iv.held_ns, default=None)
        ws = [w for w in verdict.waits if w.qubot == qubot]
        qubots.append(
            QubotSummary(
                qubot,
                occ.incarnations.get(qubot, 0),
                occ.states[qubot],
                sum(1 for mv in occ.moves if mv.qubot == qubot),
                len({iv.cell for iv in ivs}),
                sum(iv.held_ns for iv in ivs),
                longest.cell if longest else None,
                longest.held_ns if longest else 0,
                len(ws),
                sum(w.waited_ns for w in ws),
                max(0, occ.end_ns - seen[qubot]) if qubot in seen else 0,
            )
        )
    grouped: dict[tuple[str, str], list[int]] = {}
    for w in verdict.waits:
        grouped.setdefault((w.qubot, w.waiting_for or "?"), []).append(w.waited_ns)
    pairs = [WaitPair(a, b, len(ns), sum(ns), max(ns)) for (a, b), ns in sorted(grouped.items())]
    return CheckReport(path, verdict, qubots, pairs)


def observations(items: Iterable[Item], skipped: Counter[str]) -> Iterable[Observation]:
    for item in items:
        obs = observation(item.decoded())
        if isinstance(obs, str):
            skipped[obs] += 1
        else:
            yield obs


def check_recording(rec: Recording, window_ns: int = STATE_PERIOD_NS) -> CheckReport:
    """The verdict on one open recording; open intervals end at its last message (of any
    channel: a qubot killed before the end holds its cell until then)."""
    skipped: Counter[str] = Counter()
    obs = list(observations(rec.messages(topics=wants), skipped))
    end = rec.scanned_end_ns or None  # a scan passes every message: the file's own end
    if rec.summary is not None and rec.summary.statistics is not None and rec.summary.statistics.message_count:
        end = max(end or 0, rec.summary.statistics.message_end_time)
    last_seen: dict[str, int] = {}
    for o in obs:
        last_seen[o.qubot] = max(last_seen.get(o.qubot, 0), o.stamp_ns)
    report = summarise(rec.path, check(obs, end, window_ns), last_seen)
    report.skipped = skipped
    scan = rec.scan_end
    if scan is not None:
        report.file_state, report.lost = scan.state, scan.lost
        report.file_note = scan.describe() if scan.state != "complete" else ""
    return report


def _s(ns: int, origin: int) -> str:
    return f"{(ns - origin) / 1e9:.3f}"


def qubot_rows(report: CheckReport) -> list[list[object]]:
    rows: list[list[object]] = []
    for q in report.qubots:
        hold = f"{list(q.longest_cell)} {q.longest_ns / 1e9:.1f} s" if q.longest_cell else "-"
        rows.append(
            [
                q.qubot,
                q.incarnations,
                q.states,
                q.moves,
                q.cells,
                f"{q.held_ns / 1e9:.1f}",
                hold,
                q.waits,
                f"{q.waited_ns / 1e9:.1f}",
                f"{q.silent_ns / 1e9:.1f}",
            ]
        )
    return rows


def conflict_rows(report: CheckReport) -> list[list[object]]:
    o = report.origin_ns
    return [
        [c.kind, list(c.cell), c.first, c.second, _s(c.start_ns, o), f"{(c.end_ns - c.start_ns) / 1e6:.1f}"]
        for c in report.verdict.conflicts
    ]


def swap_rows(report: CheckReport) -> list[list[object]]:
    o = report.origin_ns
    return [
        [
            f"{s.a} <-> {s.b}",
            f"{list(s.a_cell)} <-> {list(s.b_cell)}",
            _s(min(s.a_ns, s.b_ns), o),
            f"{abs(s.a_ns - s.b_ns) / 1e6:.1f}",
        ]
        for s in report.verdict.swaps
    ]


def pair_rows(report: CheckReport) -> list[list[object]]:
    return [[p.qubot, p.waiting_for, p.waits, f"{p.total_ns / 1e9:.2f}", f"{p.max_ns / 1e9:.2f}"] for p in report.pairs]


def summary_lines(report: CheckReport) -> list[str]:
    v, occ = report.verdict, report.verdict.occupancy
    w = report.wait_stats()
    timing = "approximate (states without moved_ns: times are stamps)" if occ.approximate else "exact (moved_ns)"
    lines = [
        f"{len(v.conflicts)} vertex conflict(s), {len(v.swaps)} swap(s) over {sum(occ.states.values())} states "
        f"of {len(occ.states)} qubot(s); intervals {timing}",
        f"waits: {w['count']} (mean {w['mean_s']:.2f} s, max {w['max_s']:.2f} s, {w['open']} still open at the end)",
    ]
    extra = []
    if occ.duplicates:
        extra.append(f"{occ.duplicates} duplicate state(s) ignored")
    if occ.jumps:
        extra.append(f"{occ.jumps} move(s) of more than one cell (states missing between)")
    if occ.unseen_returns:
        extra.append(f"{occ.unseen_returns} return(s) to a cell with the trip away unrecorded")
    if report.skipped:
        extra.append(
            f"{sum(report.skipped.values())} state(s) skipped: "
            + ", ".join(f"{k} {n}" for k, n in report.skipped.items())
        )
    if extra:
        lines.append("; ".join(extra))
    if report.file_note:
        lines.append(f"file {report.file_note}: the check covers the states read")
    return lines
