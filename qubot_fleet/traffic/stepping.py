"""The stepping protocol: a planner asked, tick by tick, where each agent goes next.

Lifelong MAPF never ends, so its planners are not asked for whole paths but for one
tick at a time::

    class StepPlanner(Protocol):
        def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]: ...

* ``positions[i]``: agent i's cell now (all distinct);
* ``goals[i]``: where agent i is headed, or None when it is *stopped* (dead, offline,
  out of service): it will not move, and every other agent must go around it;
* the answer: agent i's cell one tick (0.1 s, the qubots' 10 Hz) later, which is its
  own cell or a 4-connected free neighbour; a stopped agent's answer is its own cell.

A planner is built for one floor and one seed, and called once per tick, in tick order,
for one run: it may keep state between calls (priorities, a windowed plan, the grants
of a schedule), and it must read any change of ``goals`` from the call itself (an
agent that reached its goal has a new one at the next call). It never sees a clock:
the simulation times each call from outside. To add a planner (the fleet's own rules
among them), write a class with this ``step``, and register a factory
``(floor, seed) -> StepPlanner`` under a name in ``traffic/planners.py``: every
benchmark and study then runs it on the same task streams as the others.

``run_to_completion`` makes a one-shot solver of any step planner: step until every
agent is on its goal at once, or a step limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.instance import Instance, Solution, solved
from qubot_fleet.world.grid import Cell

__all__ = ["PlannerFactory", "StepPlanner", "checked_step", "run_to_completion"]


class StepPlanner(Protocol):
    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]: ...


class PlannerFactory(Protocol):
    def __call__(self, floor: Floor, seed: int) -> StepPlanner: ...


def checked_step(
    floor: Floor, planner: StepPlanner, positions: Sequence[Cell], goals: Sequence[Cell | None]
) -> list[Cell]:
    """One tick of the planner, its answer checked: a non-move, or a stopped agent moved,
    is the planner's bug (a ValueError naming it), never a silent teleport."""
    nxt = list(planner.step(positions, goals))
    if len(nxt) != len(positions):
        raise ValueError(f"planner answered {len(nxt)} cells for {len(positions)} agents")
    for i, (a, b) in enumerate(zip(positions, nxt)):
        floor.check_move(i, a, b)
        if goals[i] is None and a != b:
            raise ValueError(f"planner moved stopped agent {i} from {a} to {b}")
    return nxt


def run_to_completion(planner: StepPlanner, instance: Instance, max_steps: int) -> Solution:
    """The step planner's paths until all agents stand on their goals at one tick, or
    ``failed`` after ``max_steps`` ticks (a livelock, a deadlock, or just too slow)."""
    floor = instance.floor
    stopped = list(instance.stopped)
    positions = [*instance.starts, *stopped]
    goals: list[Cell | None] = [*instance.goals, *(None for _ in stopped)]
    paths: list[list[Cell]] = [[c] for c in instance.starts]
    n = instance.agents
    for tick in range(max_steps + 1):
        if all(positions[i] == instance.goals[i] for i in range(n)):
            return solved(instance, paths, tick)
        if tick == max_steps:
            break
        positions = checked_step(floor, planner, positions, goals)
        for i in range(n):
            paths[i].append(positions[i])
    return Solution("failed", expanded=max_steps, reason=f"not all agents on their goals after {max_steps} steps")
