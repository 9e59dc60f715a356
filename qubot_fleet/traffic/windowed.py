"""Windowed prioritized planning: RHCR (Li, Tinka, Kiesel, Durham, Kumar and Koenig,
AAAI 2021) with prioritized planning as its windowed solver.

Every ``replan`` ticks (RHCR's h) each agent's path is planned ``window`` ticks ahead
(RHCR's w, here H >= h) with space-time A* against the paths of the agents before it;
conflicts beyond the window are ignored, which is what makes lifelong planning cheap.
Between replans the agents follow the plan; an agent that reaches its goal inside the
window holds it until the next replan picks up its new goal (RHCR plans a sequence of
goals instead; one goal per agent keeps the stream identical for every planner).

Priorities: the agents planned first are those whose last plan failed, then the
longest remaining trip, ties by index. When some agent finds no path in the window
(a higher one's path runs over its cell), the failed agents go first and the round is
tried again, up to ``attempts`` times; after that, agents that still fail wait out the
window in place (their cells reserved before anyone plans) and the others are planned
again, until a round succeeds. It always does: with every agent staying, nobody moves
and the agents stand on distinct cells. ``fallbacks`` counts the rounds that needed
stayers; the stayers go first at the next replan.
"""

from __future__ import annotations

from collections.abc import Sequence

from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.spacetime import Reservations, space_time_astar
from qubot_fleet.world.grid import Cell

__all__ = ["WindowedPlanner"]


class WindowedPlanner:
    def __init__(self, floor: Floor, seed: int = 0, *, window: int = 10, replan: int = 5, attempts: int = 3) -> None:
        if not 1 <= replan <= window:
            raise ValueError(f"need 1 <= replan <= window, got replan={replan}, window={window}")
        self.floor = floor
        self.window = window
        self.replan = replan
        self.attempts = attempts
        self.fallbacks = 0
        self._plan: list[list[Cell]] = []
        self._age = 0
        self._first: set[int] = set()

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
        fresh = len(self._plan) == len(positions) and all(p[0] == c for p, c in zip(self._plan, positions))
        if not fresh or self._age >= self.replan:
            self._plan, self._age = self._plan_window(positions, goals), 0
        self._age += 1
        nxt = [p[1] if len(p) > 1 else p[0] for p in self._plan]
        self._plan = [p[1:] if len(p) > 1 else p for p in self._plan]
        return nxt

    def _plan_window(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[list[Cell]]:
        floor = self.floor.around_stopped(positions, goals)
        movers = [i for i, g in enumerate(goals) if g is not None]
        trip = {i: floor.distance(positions[i], goals[i]) for i in movers}  # type: ignore[arg-type]
        stay: set[int] = set()
        for attempt in range(self.attempts + len(movers)):
            order = sorted(movers, key=lambda i: (i not in self._first, -trip[i], i))
            plans, failed = self._round(floor, positions, goals, [i for i in order if i not in stay], stay)
            if not failed:
                self._first = set()
                self.fallbacks += bool(stay)
                return plans
            self._first = failed | self._first
            if attempt + 1 >= self.attempts:
                stay |= failed  # from here on, the agents that keep failing wait out the window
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
        table = Reservations()
        plans: list[list[Cell]] = [[c] for c in positions]
        for i, g in enumerate(goals):
            if g is None:
                table.hold(positions[i], 0)
            elif i in stay:
                plans[i] = [positions[i]] * (self.window + 1)
                table.reserve_path(plans[i], hold=False)
        failed: set[int] = set()
        for i in order:
            goal = goals[i]
            if goal is None:  # stopped agents are not in the order
                continue
            path = space_time_astar(floor, positions[i], goal, table, window=self.window)
            if path is None:
                failed.add(i)
                continue
            plans[i] = path
            table.reserve_path(path, hold=False)
        return plans, failed
