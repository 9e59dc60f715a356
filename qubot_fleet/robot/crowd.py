"""Qubots on one floor in one process: the fleet's traffic rules without a network.

Why: the traffic protocol's promises (no shared cell, no swap, a follower enters only
after the holder left, no task waits forever) must hold whatever order qubots tick in
and whichever messages are lost. Here the real pieces run together: each qubot is a
`QubotRuntime` on its own `Qubot` (MQCU, controller, actuator), with a `TrafficClient`
whose `send` calls one `TrafficSchedule` directly. A seeded random order of ticks, lost
replies, delayed and reordered state reports and qubots that stop forever stand in for
the mesh; the property tests and the in-process benchmark both drive this class.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.runtime import EventOut, QubotRuntime
from qubot_fleet.robot.traffic import TrafficClient, joint_solver
from qubot_fleet.tasks.params import NavigateParams, TaskParams
from qubot_fleet.traffic.protocol import Answer, Ask, Report
from qubot_fleet.traffic.schedule import TrafficSchedule
from qubot_fleet.world.grid import Cell, World

__all__ = ["Crowd", "CrowdPlanner", "CrowdQubot", "Losses"]

TICK_NS = 100_000_000  # qubots tick at 10 Hz


@dataclass(frozen=True)
class Losses:
    """What the simulated mesh does wrong, each a probability per message."""

    reply: float = 0.0  # a traffic reply lost after the schedule acted on the ask
    state: float = 0.0  # a state report lost
    delay: float = 0.0  # a state report delayed by one to three ticks (so reordered)


@dataclass
class CrowdQubot:
    qubot_id: str
    robot: Qubot
    runtime: QubotRuntime
    client: TrafficClient
    stopped: bool = False  # stopped forever: no ticks, no reports, its token gone
    events: list[EventOut] = field(default_factory=list)


class Crowd:
    """A schedule and its qubots, ticked in a seeded random order; `now` is simulated."""

    def __init__(
        self,
        world: World,
        starts: Sequence[Cell],
        *,
        seed: int = 0,
        losses: Losses = Losses(),
        solver_for: Callable[[Qubot], Callable[..., object]] | None = None,
        decision_budget: int | None = None,
    ) -> None:
        self.world = world
        self.now = 1_000 * TICK_NS
        self.schedule = TrafficSchedule(world)
        self.rng = np.random.default_rng(seed)
        self.losses = losses
        self._late: list[tuple[int, Report]] = []
        self.entries: list[tuple[int, str, Cell, Cell]] = []  # (tick, qubot, from, to): every physical move
        self.tick_no = 0
        self.violations: list[tuple[int, str, str, Cell]] = []  # (tick, mover, occupant, cell)
        self.qubots: list[CrowdQubot] = []
        for i, start in enumerate(starts):
            qid = f"q{i + 1:02d}"
            robot = Qubot(world, start, seed=seed * 1000 + i, decision_budget=decision_budget)
            client = TrafficClient(qid, boot_ns=self.now, send=self._sender(qid), clock=lambda: self.now)
            robot.traffic = client
            if solver_for is not None:
                client.solver = solver_for(robot)  # type: ignore[assignment]
            fq = CrowdQubot(qid, robot, QubotRuntime(qid, robot), client)
            robot.on_move = self._mover(fq)
            self.qubots.append(fq)
            self.schedule.report(client.report(robot.cell, "idle", None, False), self.now)

    def _sender(self, qid: str) -> Callable[[Ask], Answer | None]:
        def send(ask: Ask) -> Answer | None:
            answer = self.schedule.ask(ask, self.now)
            return None if self.rng.random() < self.losses.reply else answer

        return send

    def _mover(self, fq: CrowdQubot) -> Callable[[Cell], None]:
        last = {"cell": fq.robot.cell}

        def moved(cell: Cell) -> None:
            self.entries.append((self.tick_no, fq.qubot_id, last["cell"], cell))
            last["cell"] = cell
            for other in self.qubots:
                if other is not fq and other.robot.cell == cell:
                    self.violations.append((self.tick_no, fq.qubot_id, other.qubot_id, cell))

        return moved

    # -- driving ------------------------------------------------------------------------
    def assign(self, index: int, task_id: str, goal: Cell | TaskParams, wait_s: float = 30.0) -> bool:
        """A navigate to `goal` (patience `wait_s`), or any task's own params."""
        fq = self.qubots[index]
        params = goal if not isinstance(goal, tuple) else NavigateParams(goal=goal, patience=wait_s)
        return fq.runtime.assign(task_id, params, 1).accepted

    def stop(self, index: int) -> None:
        """The qubot dies: no more ticks or reports, and its token goes."""
        fq = self.qubots[index]
        fq.stopped = True
        fq.runtime.shutdown()
        self.schedule.liveliness(fq.qubot_id, False, self.now)

    def tick(self) -> None:
        self.tick_no += 1
        self.now += TICK_NS
        by_id = {fq.qubot_id: fq for fq in self.qubots}
        for qubot, cell, _group in self.schedule.directives(self.now):  # the mainframe's puts to idle qubots
            fq = by_id.get(qubot)
            idle = fq is not None and not fq.stopped and fq.runtime.snapshot().task_id is None
            if fq is not None and idle and self.rng.random() >= self.losses.reply:
                fq.client.offer(cell)
        for i in self.rng.permutation(len(self.qubots)):
            fq = self.qubots[int(i)]
            if fq.stopped:
                continue
            fq.runtime.tick()
            fq.events.extend(fq.runtime.drain_events())
            self._report(fq)
        due = [r for t, r in self._late if t <= self.tick_no]
        self._late = [(t, r) for t, r in self._late if t > self.tick_no]
        for rep in due:
            self.schedule.report(rep, self.now)

    def _report(self, fq: CrowdQubot) -> None:
        snap = fq.runtime.snapshot()
        view = fq.client.state_view()
        rep = Report(
            fq.qubot_id,
            fq.client.boot_ns,
            view.report,
            snap.cell,
            view.granted,
            snap.status,
            snap.goal,
            snap.goal is not None,
        )
        roll = self.rng.random()
        if roll < self.losses.state:
            return
        if roll < self.losses.state + self.losses.delay:
            self._late.append((self.tick_no + int(self.rng.integers(1, 4)), rep))
            return
        self.schedule.report(rep, self.now)

    # -- checks -------------------------------------------------------------------------
    def cells(self) -> dict[str, Cell]:
        return {fq.qubot_id: fq.robot.cell for fq in self.qubots}

    def finals(self) -> dict[str, EventOut]:
        """Each task's final event, by task id."""
        return {ev.task_id: ev for fq in self.qubots for ev in fq.runtime.finals()}

    def busy(self) -> list[str]:
        return [fq.qubot_id for fq in self.qubots if not fq.stopped and fq.runtime.snapshot().task_id is not None]


class CrowdPlanner:
    """The fleet's own rules as a step planner (traffic.stepping): a `Crowd` of real
    runtimes under one schedule, ticked once per step, so the fleet sits in the same
    tables as the reference planners. An agent whose goal changes while it is idle gets a
    navigate task to it; an agent whose goal is None is stopped for good."""

    def __init__(self, floor: object, seed: int, decision_budget: int | None = None) -> None:
        self.world: World = floor.world  # type: ignore[attr-defined]
        self.seed = seed
        self.decision_budget = decision_budget
        self.crowd: Crowd | None = None
        self._given: list[Cell | None] = []
        self._tasks = 0

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
        if self.crowd is None:
            self.crowd = Crowd(
                self.world,
                list(positions),
                seed=self.seed,
                solver_for=lambda robot: joint_solver(robot),
                decision_budget=self.decision_budget,
            )
            self._given = [None] * len(positions)
        crowd = self.crowd
        for i, goal in enumerate(goals):
            fq = crowd.qubots[i]
            if goal is None:
                if not fq.stopped:
                    crowd.stop(i)
                continue
            idle = fq.runtime.snapshot().task_id is None
            if idle and fq.robot.cell != goal and (goal != self._given[i] or idle):
                crowd.assign(i, f"t{self._tasks:05d}", goal)
                self._tasks += 1
                self._given[i] = goal
        crowd.tick()
        return [fq.robot.cell for fq in crowd.qubots]
