"""Who waits for whom: the group a waiting qubot leads, and the cells held around it.

A chain of waits that closes is a deadlock; one that ends at an idle qubot, waited on
for `yield_after_ns`, is a yield (the idle one can step aside). Pure functions of the
schedule's rows (`holders.py`); the schedule opens the group and sets the problem.
"""

from __future__ import annotations

from collections.abc import Mapping

from qubot_fleet.traffic.holders import Holder, status_of
from qubot_fleet.traffic.protocol import MAX_GROUP, Member
from qubot_fleet.world.grid import Cell

MAX_STATIC = 256  # cells of stopped qubots named in one answer
NEAR = 2  # a problem's `occupied` covers cells this close to a member


def waiting_group(
    h: Holder, holders: Mapping[str, Holder], now: int, yield_after_ns: int
) -> tuple[list[Holder], bool] | None:
    """The members of the group `h` is in (a cycle: deadlocked, True; else a chain that
    ends at an idle qubot, False), or None when `h` waits in no group that needs one now."""
    chain, cur = [h], holders.get(h.wait.holder) if h.wait else None
    while cur is not None and cur not in chain:
        chain.append(cur)
        cur = holders.get(cur.wait.holder) if cur.wait and cur.alive else None
    if cur is not None:  # a cycle
        members = chain[chain.index(cur) :]
        return (members, True) if h in members else None
    end = chain[-1]
    if end is h or status_of(end) != "idle" or h.wait is None:
        return None
    if now - h.wait.since_ns < yield_after_ns:
        return None
    return chain[-MAX_GROUP:], False


def occupied_near(
    owner: Mapping[Cell, str], reserved: Mapping[Cell, str], names: set[str], members: tuple[Member, ...]
) -> tuple[Cell, ...]:
    """Cells within NEAR of a member held or reserved by a qubot outside the group."""
    near: set[Cell] = set()
    for m in members:
        r0, c0 = m.cell
        for r in range(r0 - NEAR, r0 + NEAR + 1):
            for c in range(c0 - NEAR, c0 + NEAR + 1):
                held = owner.get((r, c)) or reserved.get((r, c))
                if held is not None and held not in names:
                    near.add((r, c))
    return tuple(sorted(near))[:MAX_STATIC]
