"""Windowed prioritized planning: RHCR (Li, Tinka, Kiesel, Durham, Kumar and Koenig,
AAAI 2021) with prioritized planning as its windowed solver.

Every ``replan`` ticks (RHCR's h) each agent's path is planned ``window`` ticks ahead
(RHCR's w, here H >= h) with space-time A* against the paths of the agents before it;
conflicts beyond the window are ignored, which is what makes lifelong planning cheap.
Between replans the agents follow the plan; an agent that reaches its goal inside the
window holds it until the next replan picks up its new goal (RHCR plans a sequence of
goals instead; one goal per agent keeps the stream identical for every planner).

Priorities: the agent that has waited longest for its goal goes first (ticks since
each last stood on its goal or got a new one, as PIBT's), then the longest remaining
trip, ties by index. The waiting time keeps the order stable from one replan to the
next: with the trip length alone, two agents meeting head-on in a one-cell aisle take
turns to win and swing back and forth for ever. When some agent finds no path in the
window (one planned before it runs over its cell while it cannot see the agents
planned after it), the round is tried again with the failed agents planned early:
first right after the top agent (so the one that waited longest still moves, and the
agents in its way plan their escape knowing its path), then before everyone, up to
``attempts`` rounds; after that, agents that still fail wait out the window in place
(their cells reserved before anyone plans) and the others are planned again, until a
round succeeds. It always does: with every agent staying, nobody moves and the agents
stand on distinct cells. ``fallbacks`` counts the rounds that needed stayers.

With ``following=False`` the reservations keep a one-tick gap between holders of a
cell (``Reservations(gap=True)``): no agent enters a cell in the tick another leaves
it, the fleet's rule, so the planner is a yardstick that plays by the fleet's rules.
"""

from __future__ import annotations

from collections.abc import Sequence

from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.spacetime import Reservations, space_time_astar
from qubot_fleet.world.grid import Cell

__all__ = ["WindowedPlanner"]


class WindowedPlanner:
    def __init__(
        self,
        floor: Floor,
        seed: int = 0,
        *,
        window: int = 10,
        replan: int = 5,
        attempts: int = 3,
        following: bool = True,
    ) -> None:
        if not 1 <= replan <= window:
            raise ValueError(f"need 1 <= replan <= window, got replan={replan}, window={window}")
        self.floor = floor
        self.window = window
        self.replan = replan
        self.attempts = attempts
        self.following = following
        self.fallbacks = 0
        self._plan: list[list[Cell]] = []
        self._age = 0
        self._since: list[int] = []  # ticks since each agent last stood on its goal or got a new one
        self._goals: list[Cell | None] = []

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
        self._count(positions, goals)
        fresh = len(self._plan) == len(positions) and all(p[0] == c for p, c in zip(self._plan, positions))
        if not fresh or self._age >= self.replan:
            self._plan, self._age = self._plan_window(positions, goals), 0
        self._age += 1
        nxt = [p[1] if len(p) > 1 else p[0] for p in self._plan]
        self._plan = [p[1:] if len(p) > 1 else p for p in self._plan]
        return nxt

    def _count(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> None:
        if len(self._since) != len(positions):
            self._since, self._goals = [0] * len(positions), [None] * len(positions)
        for i, (cell, goal) in enumerate(zip(positions, goals)):
            fresh = goal != self._goals[i] or cell == goal
            self._since[i] = 0 if fresh else self._since[i] + 1
        self._goals = list(goals)

    def _plan_window(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[list[Cell]]:
        floor = self.floor.around_stopped(positions, goals)
        movers = [i for i, g in enumerate(goals) if g is not None]
        trip = {i: floor.distance(positions[i], goals[i]) for i in movers}  # type: ignore[arg-type]
        base = sorted(movers, key=lambda i: (-self._since[i], -trip[i], i))
        failed: list[int] = []  # every agent that failed in this replan, in the order it first did
        stay: set[int] = set()
        for attempt in range(self.attempts + len(movers)):
            if attempt == 0:
                order = base
            else:  # the failed agents plan early: right after the top agent, then before it too
                head = [] if attempt > 1 or not base or base[0] in failed else [base[0]]
                order = [*head, *failed, *(i for i in base if i not in failed and i not in head)]
            plans, lost = self._round(floor, positions, goals, [i for i in order if i not in stay], stay)
            if not lost:
                self.fallbacks += bool(stay)
                return plans
            failed += sorted(lost - set(failed))
            if attempt + 1 >= self.attempts:
                stay |= lost  # from here on, the agents that keep failing wait out the window
        raise RuntimeError("unreachable: once every mover stays, a round cannot fail")

    def _round(
        self,
        floor: Floor,
        positions: Sequence[Cell],
        goals: Sequence[Cell | None],
        order: Sequence[int],
        stay: set[int],
    ) -> tuple[list[list[Cell]], set[int]]:
        """One planning round: stopped and staying agents reserve their cells for the
        window, then each agent of ``order`` plans around those before it."""
        table = Reservations(gap=not self.following)
        plans: list[list[Cell]] = [[c] for c in positions]
        for i, g in enumerate(goals):
            if g is None:
                table.hold(positions[i], 0)
                continue
            if not self.following:
                table.stand(positions[i], 0, i)
            if i in stay:
                plans[i] = [positions[i]] * (self.window + 1)
                table.reserve_path(plans[i], hold=False)
        failed: set[int] = set()
        for i in order:
            goal = goals[i]
            if goal is None:  # stopped agents are not in the order
                continue
            path = space_time_astar(floor, positions[i], goal, table, window=self.window, agent=i)
            if path is None:
                failed.add(i)
                continue
            plans[i] = path
            table.reserve_path(path, hold=False)
        return plans, failed
