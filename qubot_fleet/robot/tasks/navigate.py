"""`navigate`: go to a goal cell, one cell per tick, deciding every move quantumly.

At each cell the decision QCU runs Durr-Hoyer minimum finding over the four action
costs (one step + cost-to-go of the cell the action leads to), the controller CNOTs
the decision into the actuator, the actuator measures and moves.  The cost-to-go is
the BFS distance on the map, or, when a ``learn`` task for this goal has left values
that lead here, the learned values (``Qubot.learned_costs``).  The result reports the
oracle queries spent, the quantity the paper's Table 1 counts.

With ``actions=waypoints`` an action is a waypoint (every free cell within ``radius`` moves,
``robot/waypoints.py``): one Durr-Hoyer decision over all of them, on the exact subspace
path, then the local planner's route to it, one cell per tick through the actuator. With
hundreds of waypoints this is where Grover's sqrt(N_a) beats the N_a - 1 comparisons of a
classical scan (docs/quantum.md "Where Grover pays").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Decline, Estimate, Executor, Step, TaskContext
from qubot_fleet.robot.tasks.common import check_reachable
from qubot_fleet.robot.traffic import Detours, Patience, distances_avoiding
from qubot_fleet.robot.waypoints import WaypointPlanner
from qubot_fleet.tasks.params import NavigateParams
from qubot_fleet.tasks.results import NavigateResult
from qubot_fleet.world.grid import ACTIONS, Cell, action_between

__all__ = ["Navigate"]

PROGRESS_EVERY = 5  # cells between progress events


class Navigate(Executor[NavigateParams]):
    params_type = NavigateParams

    def __init__(self, ctx: TaskContext, params: NavigateParams) -> None:
        super().__init__(ctx, params)
        self._goal: Cell = params.goal
        world = ctx.robot.world
        check_reachable(world, ctx.robot.cell, self._goal, "goal")
        self.moves = 0
        self.blocked = 0
        self.oracle_queries = 0
        self.max_moves = 4 * world.n_states  # a bound no working route exceeds
        self.cost_to_go: np.ndarray = world.distances_to(self._goal)  # replaced by learned values at start
        self.values_from = "map"
        self._decisions0: dict[str, int] = {}
        self._planner: WaypointPlanner | None = None  # waypoint actions only
        self._route: list[Cell] = []  # cells still to walk to the chosen waypoint
        self.classical = 0  # what a classical scan of the same decisions costs
        self.patience = Patience(round(params.patience * ctx.tick_hz))
        self._map_costs = self.cost_to_go
        self._walls: frozenset[Cell] = frozenset()
        self._detours = Detours(ctx.tick_hz)
        self.directed = 0  # steps taken on the traffic schedule's directive
        self._held: Cell | None = None  # the cell a refused step wanted
        self.waits = 0  # ticks the schedule refused a step
        self._run = 0  # refused ticks in a row
        self._best = float(world.distances_to(self._goal)[ctx.robot.cell])  # the closest it has been

    @classmethod
    def estimate(cls, robot: Qubot, params: NavigateParams) -> Estimate:
        try:
            d = check_reachable(robot.world, robot.cell, params.goal, "goal")
        except ValueError as exc:
            raise Decline(str(exc)) from None
        return Estimate(start=None, work=d)

    @property
    def goal(self) -> Cell | None:
        return self._goal

    def progress(self) -> dict[str, int]:
        robot = self.ctx.robot
        left = float(robot.world.distances_to(self._goal)[robot.cell])
        return {"moves_done": self.moves, **({"moves_left": int(left)} if left != float("inf") else {})}

    def start(self) -> None:
        robot = self.ctx.robot
        learned = robot.learned_costs(self._goal)
        if learned is not None:
            self.cost_to_go, self.values_from = learned, "learned"
        self._map_costs = self.cost_to_go
        self._decisions0 = robot.mqcu.decision.stats()
        if self.params.actions == "waypoints":
            self._planner = WaypointPlanner(
                robot.world, self.params.radius, goal=self._goal, cost_to_go=self.cost_to_go
            )

    def _result(self) -> dict[str, Any]:
        robot = self.ctx.robot
        return NavigateResult.model_validate(
            {
                "cell": list(robot.cell),
                "moves": self.moves,
                "blocked_moves": self.blocked,
                "oracle_queries": self.oracle_queries,
                "oracle_queries_per_move": self.oracle_queries / self.moves if self.moves else 0.0,
                "classical_queries": self.classical if self._planner is not None else 4 * self.moves,
                "actions": self.params.actions,
                "values": self.values_from,
                "waits": self.waits,
                "waited_s": round(self.waits / self.ctx.tick_hz, 3),
                "directed_moves": self.directed,
                # this task's share of the decision QCU's counters (gates, measurements, differed)
                **{
                    f"decision_{k}": v - self._decisions0.get(k, 0)
                    for k, v in robot.mqcu.decision.stats().items()
                    if k in ("gates", "measurements", "differed")
                },
            }
        ).model_dump()

    def tick(self) -> Step:
        robot = self.ctx.robot
        if robot.cell == self._goal:
            return Step.complete(self._result())
        if self.moves >= self.max_moves:
            return Step.fail(f"no arrival at {list(self._goal)} after {self.moves} moves")
        before = robot.cell
        self._avoid_stopped()
        traffic = robot.traffic
        if (
            traffic is not None
            and traffic.directive is not None
            and traffic.directive in robot.world.neighbours(before)
        ):
            wanted, moved = True, robot.enter(traffic.directive, self._goal)
            self.directed += int(moved)
        elif self._planner is not None:
            wanted, moved = True, self._waypoint_step()
        elif self._held is not None and self._run % self._detours.reroute_ticks:
            # waiting for a cell: ask for it again rather than decide again (the costs are
            # unchanged, so is their minimum); a fresh decision every traffic.REROUTE_S
            wanted, moved = True, robot.enter(self._held, self._goal)
        else:
            move, decision = robot.plan_step(robot.action_costs(self.cost_to_go), goal=self._goal)
            self.oracle_queries += decision.oracle_queries
            target = robot.world.step(before, move.action)
            wanted, moved = target != before, move.moved
            self._held = target
        refused = wanted and not moved  # the schedule said no: a wait, not a move
        self._held = self._held if refused else None
        self.waits += int(refused)
        self._run = self._run + 1 if refused else 0
        if traffic is not None:
            if self._closer():
                self.patience.progress()
            elif self.patience.stall():
                return Step.fail(
                    f"no progress towards {list(self._goal)} for {self.patience.stalled / self.ctx.tick_hz:.1f} s, "
                    f"at {list(robot.cell)}: waiting for {traffic.blocked_reason()}",
                    result=self._result(),
                )
        if refused:
            return Step()
        self.moves += 1
        self.blocked += 0 if moved else 1
        if robot.cell == self._goal:
            return Step.complete(self._result())
        if self.moves % PROGRESS_EVERY == 0:
            return Step(progress={"cell": list(robot.cell), "moves": self.moves, "oracle_queries": self.oracle_queries})
        return Step()

    def _closer(self) -> bool:
        """True when this tick brought the qubot closer to its goal than it has ever been:
        only that resets its patience, so stepping back and forth is no way to wait forever."""
        d = float(self._map_costs[self.ctx.robot.cell]) if self.values_from == "map" else self._best
        if d < self._best:
            self._best = d
            return True
        return False

    def _avoid_stopped(self) -> None:
        """Costs that route around stopped qubots, and around a parked one after a while."""
        traffic = self.ctx.robot.traffic
        if traffic is None:
            return
        walls = set(self._detours.walls(traffic, self._run))
        walls.discard(self._goal)
        frozen = frozenset(walls)
        if frozen == self._walls:
            return
        self._walls = frozen
        robot = self.ctx.robot
        costs = distances_avoiding(robot.world, self._goal, frozen) if frozen else self._map_costs
        # no way around: keep the map's costs and wait for the cell (bounded by `wait`)
        self.cost_to_go = costs if np.isfinite(costs[robot.cell]) else self._map_costs
        if self._planner is not None:
            self._route = []

    def _waypoint_step(self) -> bool:
        """One cell along the route to the current waypoint; a new decision when it is walked."""
        robot = self.ctx.robot
        if self._planner is None:
            raise RuntimeError("a waypoint step without waypoint actions")
        if not self._route:
            d = self._planner.decide(robot.cell, robot.task_rng, method="subspace")
            self.oracle_queries += d.oracle_queries
            self.classical += d.classical_comparisons
            self._route = list(d.path[1:])
        nxt = self._route[0]
        move = robot.actuator.execute(robot.world, robot.cell, ACTIONS.index(action_between(robot.cell, nxt)))
        if move.moved and not robot.enter(move.after, self._goal):
            return False  # the same cell is asked for again next tick
        self._route.pop(0)
        return move.moved
