"""Prioritized planning (Silver 2005; Erdmann and Lozano-Perez 1987) on space-time A*.

Agents are planned one at a time in priority order, each around the paths of those
before it (vertex and edge reservations, and goal holds: an agent that has arrived
owns its goal). Fast and incomplete: a low-priority agent may find every route taken
(its goal inside another's path, or its start run over), and then the whole plan
fails. The default order is the usual heuristic, the longest trip first, so short
trips fit around long ones; ties by agent index.
"""

from __future__ import annotations

from collections.abc import Sequence

from qubot_fleet.traffic.instance import Instance, Solution, solved
from qubot_fleet.traffic.spacetime import Reservations, space_time_astar
from qubot_fleet.world.grid import Cell

__all__ = ["plan_prioritized", "priority_order"]


def priority_order(instance: Instance) -> list[int]:
    """Longest shortest-path first."""
    floor = instance.floor
    trips = [floor.distance(s, g) for s, g in zip(instance.starts, instance.goals)]
    return sorted(range(instance.agents), key=lambda i: (-trips[i], i))


def plan_prioritized(instance: Instance, order: Sequence[int] | None = None) -> Solution:
    """Every agent's path in ``order`` (default ``priority_order``), or ``failed`` naming
    the first agent no path was found for."""
    order = priority_order(instance) if order is None else list(order)
    if sorted(order) != list(range(instance.agents)):
        raise ValueError(f"order must list each of the {instance.agents} agents once, got {order}")
    table = Reservations()
    for cell in instance.stopped:
        table.hold(cell, 0)
    paths: dict[int, list[Cell]] = {}
    for searched, i in enumerate(order, 1):
        path = space_time_astar(instance.floor, instance.starts[i], instance.goals[i], table)
        if path is None:
            return Solution("failed", expanded=searched, reason=f"no path for agent {i} around {searched - 1} others")
        paths[i] = path
        table.reserve_path(path)
    return solved(instance, [paths[i] for i in range(instance.agents)], len(order))
