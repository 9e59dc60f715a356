"""Lifelong MAPF: agents that reach a goal draw the next one, for a fixed number of ticks.

The task stream is a seeded value, the same for every planner: the agents' start
cells, and agent i's k-th goal (a cell drawn from the floor by a generator seeded with
(seed, i, k)). A drawn goal equal to the agent's own cell, on a stopped agent's cell or
cut off by stopped agents is skipped (the agent takes its (k+1)-th), which depends only
on the previous goal, so every planner sees the same goals in the same order per agent. Stopped agents (a dead
qubot) never get a task and never move. The fixed batch of the makespan: one goal per
agent, all distinct (a second seeded draw), run until each has arrived on its own.

A tick is 0.1 s (the qubots run at 10 Hz). The figures, per run:

* throughput: goals reached per moving agent per minute;
* wait: agent-ticks spent not moving while not on the goal, as a share of all moving
  agents' ticks, and per goal reached (in seconds);
* makespan: ticks until every agent of the batch has arrived on its goal (None: not
  within the limit);
* conflicts: vertex, swap and following counts (traffic.conflicts) over every tick;
* planning time per tick, mean and 99th percentile, read from the clock the caller
  hands in (this module has none of its own).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from qubot_fleet.traffic.conflicts import ConflictCount, step_conflicts
from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.stepping import PlannerFactory, StepPlanner, checked_step
from qubot_fleet.world.grid import Cell

__all__ = ["TICK_S", "BatchRun", "LifelongRun", "TaskStream", "TrafficMetrics", "measure", "run_batch", "run_lifelong"]

TICK_S = 0.1

Clock = Callable[[], float]


@dataclass(frozen=True, eq=False)
class TaskStream:
    """The seeded tasks of one run: who starts where, which goals come, who is stopped."""

    floor: Floor
    agents: int
    seed: int
    stopped: frozenset[int] = frozenset()

    def __post_init__(self) -> None:
        if not 1 <= self.agents <= len(self.floor.cells) // 2:
            raise ValueError(
                f"{self.agents} agents do not fit {self.floor.world.name} (at most half its {len(self.floor.cells)} free cells)"
            )
        if any(not 0 <= i < self.agents for i in self.stopped):
            raise ValueError(f"stopped agents must be in 0..{self.agents - 1}, got {sorted(self.stopped)}")

    @cached_property
    def _starts(self) -> tuple[Cell, ...]:
        cells = self.floor.cells
        picks = np.random.default_rng((self.seed, 0)).permutation(len(cells))[: self.agents]
        return tuple(cells[int(k)] for k in picks)

    @cached_property
    def _open(self) -> Floor:
        """The floor as the moving agents have it: the stopped agents' cells closed."""
        return self.floor.without(self._starts[i] for i in self.stopped)

    def starts(self) -> tuple[Cell, ...]:
        return self._starts

    def goal(self, agent: int, k: int) -> Cell:
        """Agent ``agent``'s k-th drawn goal (before the skipping rule)."""
        cells = self.floor.cells
        return cells[int(np.random.default_rng((self.seed, 1, agent, k)).integers(len(cells)))]

    def next_goal(self, agent: int, k: int, here: Cell) -> tuple[Cell, int]:
        """The goal of ``agent`` at ``here`` from draw k on, and the next draw's index: a
        draw on its own cell, on a stopped agent or cut off from it by them is skipped."""
        reach = self._open.distances(here)
        while True:
            goal = self.goal(agent, k)
            k += 1
            if goal != here and goal in reach:
                return goal, k

    def batch_goals(self) -> tuple[Cell | None, ...]:
        """One goal per moving agent, all distinct, each reachable from its start."""
        cells = self.floor.cells
        order = [cells[int(k)] for k in np.random.default_rng((self.seed, 2)).permutation(len(cells))]
        used: set[Cell] = set()
        out: list[Cell | None] = []
        for i, start in enumerate(self._starts):
            if i in self.stopped:
                out.append(None)
                continue
            reach = self._open.distances(start)
            goal = next(c for c in order if c not in used and c in reach)
            used.add(goal)
            out.append(goal)
        return tuple(out)


@dataclass(frozen=True)
class LifelongRun:
    ticks: int
    moving: int  # agents that are not stopped
    goals_reached: int
    wait_ticks: int
    conflicts: ConflictCount
    plan_s: tuple[float, ...] = field(repr=False)

    @property
    def throughput(self) -> float:
        """Goals per moving agent per minute."""
        minutes = self.ticks * TICK_S / 60.0
        return self.goals_reached / self.moving / minutes if self.moving and minutes else 0.0

    @property
    def wait_share(self) -> float:
        return self.wait_ticks / (self.moving * self.ticks) if self.moving and self.ticks else 0.0

    @property
    def wait_per_goal_s(self) -> float | None:
        return self.wait_ticks * TICK_S / self.goals_reached if self.goals_reached else None


@dataclass(frozen=True)
class BatchRun:
    makespan: int | None  # ticks, None when not all arrived within the limit
    limit: int
    conflicts: ConflictCount


def run_lifelong(floor: Floor, planner: StepPlanner, stream: TaskStream, ticks: int, clock: Clock) -> LifelongRun:
    positions = list(stream.starts())
    goals: list[Cell | None] = [None] * stream.agents
    drawn = [0] * stream.agents
    for i in range(stream.agents):
        if i not in stream.stopped:
            goals[i], drawn[i] = stream.next_goal(i, 0, positions[i])
    reached = waits = 0
    vertex = swap = following = 0
    plan_s: list[float] = []
    for _ in range(ticks):
        t0 = clock()
        nxt = checked_step(floor, planner, positions, goals)
        plan_s.append(clock() - t0)
        c = step_conflicts(positions, nxt, keep=False)
        vertex, swap, following = vertex + c.vertex, swap + c.swap, following + c.following
        for i, goal in enumerate(goals):
            if goal is None:
                continue
            if nxt[i] == positions[i] and positions[i] != goal:
                waits += 1
            if nxt[i] == goal:
                reached += 1
                goals[i], drawn[i] = stream.next_goal(i, drawn[i], goal)
        positions = nxt
    moving = stream.agents - len(stream.stopped)
    return LifelongRun(ticks, moving, reached, waits, ConflictCount(vertex, swap, following), tuple(plan_s))


def run_batch(floor: Floor, planner: StepPlanner, stream: TaskStream, limit: int) -> BatchRun:
    """Ticks until every agent has arrived on its batch goal (a task completes on
    arrival, as a navigate task does; an agent that has arrived keeps its goal, so it
    stays there unless its planner moves it aside and back)."""
    positions = list(stream.starts())
    goals = list(stream.batch_goals())
    waiting = {i for i, g in enumerate(goals) if g is not None and positions[i] != g}
    total = ConflictCount()
    for tick in range(limit + 1):
        if not waiting:
            return BatchRun(tick, limit, total)
        if tick == limit:
            break
        nxt = checked_step(floor, planner, positions, goals)
        total = total + step_conflicts(positions, nxt, keep=False)
        positions = nxt
        waiting = {i for i in waiting if positions[i] != goals[i]}
    return BatchRun(None, limit, total)


@dataclass(frozen=True)
class TrafficMetrics:
    """One benchmark row: a planner (or the fleet) on one stream."""

    planner: str
    agents: int
    ticks: int
    goals_reached: int
    throughput: float  # goals per moving agent per minute
    wait_share: float
    wait_per_goal_s: float | None
    makespan_ticks: int | None
    batch_limit: int
    vertex: int
    swap: int
    following: int
    plan_ms_mean: float
    plan_ms_p99: float


def metrics_row(name: str, stream: TaskStream, life: LifelongRun, batch: BatchRun) -> TrafficMetrics:
    """The row from both runs; conflicts are the two runs' together."""
    conflicts = life.conflicts + batch.conflicts
    ms = np.asarray(life.plan_s, dtype=float) * 1e3 if life.plan_s else np.zeros(1)
    return TrafficMetrics(
        planner=name,
        agents=stream.agents,
        ticks=life.ticks,
        goals_reached=life.goals_reached,
        throughput=life.throughput,
        wait_share=life.wait_share,
        wait_per_goal_s=life.wait_per_goal_s,
        makespan_ticks=batch.makespan,
        batch_limit=batch.limit,
        vertex=conflicts.vertex,
        swap=conflicts.swap,
        following=conflicts.following,
        plan_ms_mean=float(ms.mean()),
        plan_ms_p99=float(np.percentile(ms, 99)),
    )


def measure(
    floor: Floor, name: str, factory: PlannerFactory, stream: TaskStream, ticks: int, clock: Clock, batch_limit: int
) -> TrafficMetrics:
    """A fresh planner for the lifelong run and another for the batch, on one stream."""
    life = run_lifelong(floor, factory(floor, stream.seed), stream, ticks, clock)
    batch = run_batch(floor, factory(floor, stream.seed), stream, batch_limit)
    return metrics_row(name, stream, life, batch)
