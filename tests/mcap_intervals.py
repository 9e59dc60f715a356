"""An independent reading of a recording's QubotStates: vertex conflicts and swaps.

Written apart from qubot_fleet.recording and qubot_fleet.traffic on purpose (only the
`mcap` library's stream reader and json), so a test can cross-check `replay check`:
two readings that agree on a crowded fleet's file are evidence, one reading is a claim.
The rules are the same as docs say: a qubot holds a cell from the `moved_ns` (else the
`stamp_ns`) of its first state there to that of its first state elsewhere; its last
cell until the end of the file; one process is one `boot_ns`, its states in `seq`
order, a repeated `seq` ignored. Entering at the instant the holder left is a conflict
("instant"); opposite moves at one instant are a swap (at most `window_ns` apart when
the states carry no move times).
"""

from __future__ import annotations

import json
from typing import Any

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

STATE_SCHEMA = "qubot_fleet.QubotState"


def read_states(path: str) -> tuple[list[dict[str, Any]], int, bool]:
    """Every QubotState in the file (any order), the last log time of any message, and
    whether the file was read to its end (False: it was cut)."""
    schemas: dict[int, str] = {}
    state_channels: set[int] = set()
    states: list[dict[str, Any]] = []
    last = 0
    whole = True
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel) and schemas.get(record.schema_id) == STATE_SCHEMA:
                    state_channels.add(record.id)
                elif isinstance(record, Message):
                    last = max(last, record.log_time)
                    if record.channel_id in state_channels:
                        states.append(json.loads(bytes(record.data)))
        except Exception:  # a cut file: what came before the cut is kept
            whole = False
    return states, last, whole


def _intervals(states: list[dict[str, Any]], end: int) -> list[tuple[str, tuple[int, int], int, int]]:
    per: dict[str, dict[tuple[int, int], dict[str, Any]]] = {}
    for s in states:
        per.setdefault(s["id"], {}).setdefault((s.get("boot_ns") or 0, s["seq"]), s)
    out = []
    for qubot, by_key in sorted(per.items()):
        cell, enter = None, 0
        for key in sorted(by_key):
            s = by_key[key]
            here = (s["cell"][0], s["cell"][1])
            if here == cell:
                continue
            t = s.get("moved_ns") or s["stamp_ns"]
            if cell is not None:
                t = max(t, enter)
                out.append((qubot, cell, enter, t))
            cell, enter = here, t
        if cell is not None:
            out.append((qubot, cell, enter, max(end, enter)))
    return out


def _moves(states: list[dict[str, Any]]) -> list[tuple[str, tuple[int, int], tuple[int, int], int]]:
    per: dict[tuple[str, int], dict[int, dict[str, Any]]] = {}
    for s in states:
        per.setdefault((s["id"], s.get("boot_ns") or 0), {}).setdefault(s["seq"], s)
    out = []
    for (qubot, _boot), by_seq in per.items():
        prev = None
        for seq in sorted(by_seq):
            s = by_seq[seq]
            here = (s["cell"][0], s["cell"][1])
            if prev is not None and here != prev[0]:
                out.append((qubot, prev[0], here, max(s.get("moved_ns") or s["stamp_ns"], prev[1])))
                prev = (here, out[-1][3])
            elif prev is None:
                prev = (here, s.get("moved_ns") or s["stamp_ns"])
    return out


def conflicts(path: str, window_ns: int = 1_000_000_000) -> dict[str, Any]:
    """{"vertex": [(kind, cell, {a, b}, start_ns)], "swaps": [({a, b}, {cell, cell})], ...}."""
    states, last, whole = read_states(path)
    end = max([last] + [max(s["stamp_ns"], s.get("moved_ns") or 0) for s in states])
    ivs = _intervals(states, end)
    vertex = []
    for i, (qa, ca, ea, la) in enumerate(ivs):
        for qb, cb, eb, lb in ivs[i + 1 :]:
            if qa == qb or ca != cb:
                continue
            if max(ea, eb) < min(la, lb):
                vertex.append(("overlap", ca, frozenset((qa, qb)), max(ea, eb)))
            elif (la == eb or lb == ea) and not (ea == la and eb == lb):
                vertex.append(("instant", ca, frozenset((qa, qb)), eb if la == eb else ea))
    moves = _moves(states)
    exact = all(s.get("moved_ns") is not None for s in states)
    window_ns = 0 if exact else window_ns  # with move times, a swap happens at one instant
    found = []
    for i, (qa, sa, da, ta) in enumerate(moves):
        for qb, sb, db, tb in moves[i + 1 :]:
            if qa != qb and sa == db and da == sb and abs(ta - tb) <= window_ns:
                found.append((frozenset((qa, qb)), frozenset((sa, da)), min(ta, tb)))
    return {
        "vertex": sorted(vertex, key=canonical),
        "swaps": sorted(found, key=canonical),
        "states": len(states),
        "whole": whole,
    }


def canonical(item: tuple[Any, ...]) -> str:
    """A sort key that does not depend on a set's iteration order."""
    return repr(tuple(sorted(map(repr, part)) if isinstance(part, frozenset) else part for part in item))
