"""`survey`: visit the given cells in order, read a sensor at each, find anomalies.

One cell per tick, like navigate (each move decided by Durr-Hoyer over the BFS
distances to the next cell on the list).  On arriving at a listed cell the chosen
sensor is read (the reading is also published as a SensorReading), continuing the
sensor's noise from its last reading over the time the route took (SECONDS_PER_MOVE
per cell: 1 m cells at 0.5 m/s).  The background is not known in advance: when the
last cell is read, the survey learns it from its own readings (robot.background: a
plane plus a drift in time, 3-sigma clipped) and flags readings whose standardised
residual passes the threshold for a whole-survey false-alarm probability of
``params.false_alarm`` (robot.anomaly).  Each verdict (one per anomaly, or one "clean") goes
through the sensing QCU: encoded in its probe qubit, read by repeated QND readouts,
and a copy sent over the quantum bus to the communication QCU; the probe keeps the last
verdict, and the result's `qnd_verdict` holds its majority read and one later QND reread.  Cells that are blocked or
cannot be reached are skipped and listed in the result.

With a traffic schedule the survey keeps the rules navigate keeps: a directive (a step out
of another's way, or this qubot's part of a joint move) is obeyed first, a parked qubot's
cell is routed around after a while (robot.traffic.Detours), and a listed cell held by a stopped qubot is
skipped. Only coming closer to the next listed cell than ever counts as progress, so
being pushed back and forth cannot wait forever.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qubot_fleet.robot.anomaly import assess, detect
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.sensors import SensorSample
from qubot_fleet.robot.tasks.base import Decline, Estimate, Executor, Step, TaskContext
from qubot_fleet.robot.tasks.common import route_length
from qubot_fleet.robot.traffic import Detours, Patience, distances_avoiding
from qubot_fleet.tasks.params import SurveyParams
from qubot_fleet.tasks.results import SurveyResult
from qubot_fleet.world.grid import Cell

__all__ = ["Survey"]

WAIT_S = 30.0  # seconds a survey goes without coming closer to its next cell before it fails
PROGRESS_EVERY = 10  # readings between progress events
# The qubot's pace, not the task's (so not a survey parameter): 1 m cells at 0.5 m/s
# (assumed; a slow patrol robot).  It sets the time between readings, hence the drift.
SECONDS_PER_MOVE = 2.0


class Survey(Executor[SurveyParams]):
    params_type = SurveyParams

    def __init__(self, ctx: TaskContext, params: SurveyParams) -> None:
        super().__init__(ctx, params)
        self.sensor: str = params.sensor
        world, robot = ctx.robot.world, ctx.robot
        cells = list(params.cells)
        _, skipped = route_length(world, cells, robot.cell)
        bad = set(skipped)
        self.skipped = [c for c in cells if c in bad]
        self.todo = [c for c in cells if c not in bad]
        if not self.todo:
            raise ValueError("no cell of params.cells can be reached")
        self.samples: list[SensorSample] = []
        self.times_s: list[float] = []
        self.moves = 0
        self.oracle_queries = 0
        self.patience = Patience(round(WAIT_S * ctx.tick_hz))  # a survey cell held by another: bounded wait
        self.waits = 0  # ticks the traffic schedule refused a step
        self.directed = 0  # steps taken on the traffic schedule's directive
        self.flags_sent = 0
        self._dist: dict[tuple[Cell, frozenset[Cell]], np.ndarray] = {}
        self._best: tuple[Cell, float] | None = None  # (next cell, the closest it has been)
        self._run = 0  # refused ticks in a row
        self._detours = Detours(ctx.tick_hz)
        self._next_progress = PROGRESS_EVERY

    @classmethod
    def estimate(cls, robot: Qubot, params: SurveyParams) -> Estimate:
        cells = list(params.cells)
        total, skipped = route_length(robot.world, cells, robot.cell)
        reachable = [c for c in cells if c not in set(skipped)]
        if not reachable:
            raise Decline("no cell of params.cells can be reached")
        first = reachable[0]
        to_first = float(robot.world.distances_to(first)[robot.cell])
        return Estimate(start=first, work=total - to_first)

    @property
    def goal(self) -> Cell | None:
        return self.todo[0] if self.todo else None

    def progress(self) -> dict[str, int]:
        return {"readings": len(self.samples)}

    def _read_here(self) -> None:
        robot = self.ctx.robot
        sensor = robot.sensors[self.sensor]
        while self.todo and self.todo[0] == robot.cell:
            self.todo.pop(0)
            now = self.moves * SECONDS_PER_MOVE
            last = self.times_s[-1] if self.times_s else now - SECONDS_PER_MOVE
            elapsed = max(now - last, sensor.sample_interval_s)
            sample = sensor.read(robot.field, robot.cell, elapsed)
            self.times_s.append(last + elapsed)
            self.samples.append(sample)
            self.ctx.readings.append(sample)

    def _result(self) -> dict[str, Any]:
        robot = self.ctx.robot
        verdict = assess(self.samples, self.times_s, robot.field.cell_size_m, self.params.false_alarm)
        res = verdict.residuals
        found = detect(res)
        read = 0
        for _ in range(max(1, len(found))):  # one verdict per anomaly, or one "clean"
            read, _transfer = robot.mqcu.report_flag(bool(found))
            self.flags_sent += 1
        reread = robot.mqcu.sensing.qnd_readout()  # the probe kept the verdict: QND reads it again
        fit = verdict.fit
        return SurveyResult.model_validate(
            {
                "sensor": self.sensor,
                "waits": self.waits,
                "waited_s": round(self.waits / self.ctx.tick_hz, 3),
                "false_alarm": self.params.false_alarm,
                "threshold_sigma": verdict.threshold_sigma if fit is not None else None,
                "noise_t": fit.sigma_t if fit is not None else None,
                "noise_nominal_t": robot.sensors[self.sensor].noise_t,
                "background": verdict.summary(),
                "readings": [[r.cell[0], r.cell[1], r.field_t, round(r.sigma, 3)] for r in res],
                "readings_columns": ["row", "col", "field_t", "residual_sigma"],
                "anomalies": [
                    {"cell": list(a.cell), "peak_sigma": a.peak_sigma, "cells": [list(c) for c in a.cells]}
                    for a in found
                ],
                "anomaly_cells": [list(a.cell) for a in found],
                "flagged": sum(1 for r in res if r.flagged),
                "skipped": [list(c) for c in self.skipped],
                "moves": self.moves,
                "directed_moves": self.directed,
                "oracle_queries": self.oracle_queries,
                "qnd_readouts": robot.mqcu.sensing.readouts,
                "qnd_verdict": {"read": read, "reread": reread},
                "bus_pairs_used": self.flags_sent,
            }
        ).model_dump()

    def tick(self) -> Step:
        robot = self.ctx.robot
        self._read_here()
        self._skip_stopped()
        if not self.todo:
            return Step.complete(self._result())
        target = self.todo[0]
        before, traffic = robot.cell, robot.traffic
        if (
            traffic is not None
            and traffic.directive is not None
            and traffic.directive in robot.world.neighbours(before)
        ):
            wanted, moved = True, robot.enter(traffic.directive, target)
            self.directed += int(moved)
        else:
            move, decision = robot.plan_step(robot.action_costs(self._costs(target)), goal=target)
            self.oracle_queries += decision.oracle_queries
            wanted, moved = robot.world.step(before, move.action) != before, move.moved
        self._run = self._run + 1 if wanted and not moved else 0
        if self._closer(target):
            self.patience.progress()
        elif self.patience.stall():
            why = traffic.blocked_reason() if traffic is not None else "no grant"
            return Step.fail(
                f"no progress towards {list(target)} for {WAIT_S:.0f} s, at {list(robot.cell)}: waiting for {why}",
                result=self._result(),
            )
        if wanted and not moved:
            self.waits += 1
            return Step()
        self.moves += 1
        self._read_here()
        if not self.todo:
            return Step.complete(self._result())
        if len(self.samples) >= self._next_progress:
            self._next_progress += PROGRESS_EVERY
            return Step(progress={"cell": list(robot.cell), "readings": len(self.samples), "left": len(self.todo)})
        return Step()

    def _closer(self, target: Cell) -> bool:
        """True when the qubot is closer to `target` than it has been since it became next."""
        robot = self.ctx.robot
        d = float(robot.world.distances_to(target)[robot.cell])
        if self._best is None or self._best[0] != target or d < self._best[1]:
            self._best = (target, d)
            return True
        return False

    def _skip_stopped(self) -> None:
        """A listed cell a stopped qubot stands on cannot be read: skip it, say so."""
        traffic = self.ctx.robot.traffic
        if traffic is None or not traffic.static:
            return
        held = [c for c in self.todo if c in traffic.static]
        if held:
            self.skipped.extend(held)
            self.todo = [c for c in self.todo if c not in traffic.static]

    def _costs(self, target: Cell) -> np.ndarray:
        """BFS distances to `target` around stopped qubots, and around parked ones for a while."""
        robot = self.ctx.robot
        traffic = robot.traffic
        walls: frozenset[Cell] = frozenset()
        if traffic is not None:
            walls = self._detours.walls(traffic, self._run) - {target}
        key = (target, walls)
        if key not in self._dist:
            if len(self._dist) > 64:
                self._dist.clear()
            costs = distances_avoiding(robot.world, target, walls) if walls else robot.world.distances_to(target)
            # no way around: the map's distances, and wait for the cell (bounded by patience)
            self._dist[key] = costs if np.isfinite(costs[robot.cell]) else robot.world.distances_to(target)
        return self._dist[key]
