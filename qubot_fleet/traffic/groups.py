"""Who waits for whom: the group a waiting qubot leads, and the cells held around it.

A chain of waits that closes is a deadlock; one that ends at an idle qubot, waited on
for `yield_after_ns`, is a yield (the idle one can step aside). A deadlock whose cycle
has no legal joint move of its own (two qubots head-on in a corridor, each with a queue
behind it) takes in the qubots queued behind it, level by level, until one exists: the
way out is for a queue to back up. Pure functions of the schedule's rows (`holders.py`);
the schedule opens the group and sets the problem.
"""

from __future__ import annotations

from collections.abc import Mapping

from qubot_fleet.traffic.holders import Holder, status_of
from qubot_fleet.traffic.protocol import MAX_GROUP, Member
from qubot_fleet.world.grid import Cell, World

MAX_STATIC = 256  # cells of stopped qubots named in one answer
NEAR = 2  # a problem's `occupied` covers cells this close to a member


def waiting_group(
    h: Holder, holders: Mapping[str, Holder], now: int, yield_after_ns: int
) -> tuple[list[Holder], bool] | None:
    """The group `h`'s waits lead to: the cycle they end in (deadlocked, True; `h` in it or
    queued behind it), or a chain that ends at an idle qubot (False), or None when `h`
    waits in no group that needs one now."""
    chain, cur = [h], holders.get(h.wait.holder) if h.wait else None
    while cur is not None and cur not in chain:
        chain.append(cur)
        cur = holders.get(cur.wait.holder) if cur.wait and cur.alive else None
    if cur is not None:  # a cycle
        return chain[chain.index(cur) :], True
    end = chain[-1]
    if end is h or status_of(end) != "idle" or h.wait is None:
        return None
    if now - h.wait.since_ns < yield_after_ns:
        return None
    return chain[-MAX_GROUP:], False


def queued_behind(members: list[Holder], holders: Mapping[str, Holder]) -> list[Holder]:
    """The live qubots waiting for a member's cell and not members themselves, by id: the
    next level of the queues behind a group."""
    names = {m.qubot for m in members}
    return sorted(
        (
            x
            for x in holders.values()
            if x.alive and x.wait is not None and x.wait.holder in names and x.qubot not in names
        ),
        key=lambda x: x.qubot,
    )


def can_move(members: list[Holder], world: World, owner: Mapping[Cell, str], reserved: Mapping[Cell, str]) -> bool:
    """Whether the group has a joint move other than all waiting: exactly when some member
    has a neighbour no one else holds (a member entering another's cell needs that one
    to move too, and such a chain, with no swap or cycle, ends in a free cell)."""
    names = {m.qubot for m in members}
    standing = {m.cell for m in members}
    for m in members:
        for cell in world.neighbours(m.cell):
            if cell in standing:
                continue
            held = owner.get(cell) or reserved.get(cell)
            if held is None or held in names:
                return True
    return False


def with_queues(
    cycle: list[Holder],
    holders: Mapping[str, Holder],
    world: World,
    owner: Mapping[Cell, str],
    reserved: Mapping[Cell, str],
) -> list[Holder]:
    """The cycle, and the queues behind it level by level while the group cannot move (at
    most MAX_GROUP members): the same group whichever of them asks."""
    members = list(cycle)
    while len(members) < MAX_GROUP and not can_move(members, world, owner, reserved):
        behind = queued_behind(members, holders)
        if not behind:
            break
        members += behind[: MAX_GROUP - len(members)]
    return members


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
