"""The qubot's task runtime: bids, assignments, cancels and ticks, without a network.

Why here and not in the node: docs/architecture.md asks for a brain testable without a network.
The node turns wire messages into calls on ``QubotRuntime`` and turns what it returns
(and the events it queues) back into wire messages; every rule of the task protocol
lives in this one class:

* bid: cost = route length to where the task starts + the executor's estimated work;
  declined with a reason for unknown kinds, a task pinned to another qubot, params
  this qubot cannot use, or "busy" while it holds a task.  A task's kind is its params'
  kind: the params are the typed object of ``qubot_fleet.tasks.params`` the node decoded.
* assign (op run): accepted -> queued event "accepted"; the next tick queues "started",
  starts the executor and ticks it.  A repeated (task_id, attempt) is acknowledged as a
  duplicate and never run twice; if it already finished here, its final event is
  queued again, so a restarted mainframe catches up.
* cancel (op cancel): the executor stops at once; event "canceled".
* tick: one executor tick; progress / completed / failed events, sensor samples and
  outgoing messages.  A running task that has said nothing for `heartbeat_ticks` ticks
  sends a progress event anyway (with the executor's `progress()` counts): the
  mainframe withdraws an attempt that stays silent past its progress deadline, so a
  hung executor (no ticks, no heartbeat) loses its task and a slow one does not.

Thread-safety: the node calls bid/assign/cancel from query-server threads and tick
from its tick thread, so every public method takes the one lock.  Events come out of
``drain_events`` in the order they happened.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.sensors import SensorSample
from qubot_fleet.robot.tasks import EXECUTORS, RESPONDERS
from qubot_fleet.robot.tasks.base import Decline, Executor, Incoming, Outgoing, Responder, TaskContext
from qubot_fleet.tasks.params import TaskParams
from qubot_fleet.world.grid import Cell

__all__ = ["AckAnswer", "BidAnswer", "EventOut", "QubotRuntime", "Snapshot", "TickOutput"]

MAX_FINISHED = 10_000  # remembered final events (for duplicate assignments)


@dataclass(frozen=True)
class EventOut:
    task_id: str
    attempt: int
    event: str
    cell: Cell
    detail: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    error: str | None = None
    progress: dict[str, int] | None = None


@dataclass(frozen=True)
class BidAnswer:
    cost: float | None
    declined: bool = False
    reason: str | None = None


@dataclass(frozen=True)
class AckAnswer:
    accepted: bool
    duplicate: bool = False
    reason: str | None = None


@dataclass
class TickOutput:
    readings: list[SensorSample] = field(default_factory=list)
    outbox: list[Outgoing] = field(default_factory=list)


@dataclass(frozen=True)
class Snapshot:
    cell: Cell
    status: str  # idle | busy
    task_id: str | None
    goal: Cell | None


@dataclass
class _Running:
    task_id: str
    attempt: int
    kind: str
    executor: Executor[Any]
    ctx: TaskContext
    started: bool = False
    quiet: int = 0  # ticks since this task's last event


class QubotRuntime:
    """One qubot's tasks, driven by calls; see the module docstring for the rules."""

    def __init__(
        self,
        qubot_id: str,
        robot: Qubot,
        executors: Mapping[str, type[Executor[Any]]] | None = None,
        responders: Mapping[str, type[Responder]] | None = None,
        heartbeat_ticks: int = 20,
        tick_hz: float = 10.0,
    ) -> None:
        self.qubot_id = qubot_id
        self.tick_hz = tick_hz
        self.heartbeat_ticks = max(1, heartbeat_ticks)
        self.robot = robot
        # looked up, never copied: a registry's classes load when first needed (robot.tasks)
        self.executors = EXECUTORS if executors is None else executors
        self._responder_classes = RESPONDERS if responders is None else responders
        self._responders: dict[str, Responder] = {}  # one per prefix, made at its first message
        self._lock = threading.RLock()
        self._current: _Running | None = None
        self._accepted: set[tuple[str, int]] = set()
        self._finished: dict[tuple[str, int], EventOut] = {}
        self._events: list[EventOut] = []
        self._pending_outbox: list[Outgoing] = []
        self.dropped_messages = 0
        self.counts: dict[str, int] = {
            "bids": 0,
            "declined": 0,
            "accepted": 0,
            "duplicates": 0,
            "refused": 0,
            "completed": 0,
            "failed": 0,
            "canceled": 0,
        }

    @property
    def kinds(self) -> list[str]:
        return sorted(self.executors)

    # -- queries from the mainframe -------------------------------------------------
    def bid(self, task_id: str, params: TaskParams, pinned: str | None = None) -> BidAnswer:
        with self._lock:
            self.counts["bids"] += 1
            answer = self._bid(task_id, params, pinned)
            if answer.declined:
                self.counts["declined"] += 1
            return answer

    def _executor_for(self, params: TaskParams) -> type[Executor[Any]] | str:
        """The executor class for these params, or why there is none here."""
        cls = self.executors.get(params.kind)
        if cls is None:
            return f"unknown kind {params.kind!r} (this qubot does {', '.join(self.kinds)})"
        if not isinstance(params, cls.params_type):
            return f"{params.kind} takes {cls.params_type.__name__}, not {type(params).__name__}"
        return cls

    def _bid(self, task_id: str, params: TaskParams, pinned: str | None) -> BidAnswer:
        kind = params.kind
        if pinned is not None and pinned != self.qubot_id:
            return BidAnswer(None, True, f"pinned to {pinned}")
        cls = self._executor_for(params)
        if isinstance(cls, str):
            return BidAnswer(None, True, cls)
        if self._current is not None:
            return BidAnswer(None, True, "busy")
        try:
            est = cls.estimate(self.robot, params)
        except Decline as exc:
            return BidAnswer(None, True, str(exc))
        except Exception as exc:  # an estimate bug declines the task, never breaks the server
            return BidAnswer(None, True, f"cannot estimate {kind}: {type(exc).__name__}: {exc}")
        route = 0.0
        if est.start is not None and est.start != self.robot.cell:
            route = float(self.robot.world.distances_to(est.start)[self.robot.cell])
        return BidAnswer(round(route + float(est.work), 6))

    def assign(self, task_id: str, params: TaskParams, attempt: int, pinned: str | None = None) -> AckAnswer:
        """op=run.  Raises nothing for a well-formed assignment: refusals are Acks."""
        kind = params.kind
        with self._lock:
            key = (task_id, attempt)
            if key in self._accepted:
                self.counts["duplicates"] += 1
                final = self._finished.get(key)
                if final is not None:
                    self._events.append(final)  # let a restarted mainframe catch up
                return AckAnswer(True, duplicate=True)
            refusal = self._refusal(task_id, params, pinned)
            if refusal is not None:
                self.counts["refused"] += 1
                return AckAnswer(False, reason=refusal)
            ctx = TaskContext(self.qubot_id, self.robot, task_id, attempt, tick_hz=self.tick_hz)
            try:
                executor = self.executors[kind](ctx, params)
            except ValueError as exc:
                self.counts["refused"] += 1
                return AckAnswer(False, reason=str(exc))
            except Exception as exc:  # an executor bug refuses the task, never breaks the server
                self.counts["refused"] += 1
                return AckAnswer(False, reason=f"cannot run {kind}: {type(exc).__name__}: {exc}")
            self._current = _Running(task_id, attempt, kind, executor, ctx)
            self._accepted.add(key)
            self.counts["accepted"] += 1
            self._emit(task_id, attempt, "accepted", detail={"kind": kind})
            return AckAnswer(True)

    def _refusal(self, task_id: str, params: TaskParams, pinned: str | None) -> str | None:
        if pinned is not None and pinned != self.qubot_id:
            return f"pinned to {pinned}"
        cls = self._executor_for(params)
        if isinstance(cls, str):
            return cls
        if self._current is not None:
            return (
                "busy"
                if self._current.task_id != task_id
                else f"busy with attempt {self._current.attempt} of {task_id}"
            )
        return None

    def cancel(self, task_id: str, attempt: int) -> AckAnswer:
        """op=cancel: stop the task if it runs here (that attempt), else say why not."""
        with self._lock:
            cur = self._current
            if cur is not None and cur.task_id == task_id and cur.attempt == attempt:
                cur.executor.cancel()
                self._current = None
                self._finish(cur, "canceled", detail={"reason": "canceled by the mainframe"})
                return AckAnswer(True)
            final = self._finished.get((task_id, attempt))
            if final is not None:
                self._events.append(final)
                return AckAnswer(True, duplicate=True)
            return AckAnswer(False, reason=f"{task_id} attempt {attempt} is not running on {self.qubot_id}")

    # -- qcomm messages -------------------------------------------------------------------
    def deliver(self, message: Incoming) -> bool:
        """Route one incoming message: to the running executor's inbox, or a responder."""
        with self._lock:
            cur = self._current
            if cur is not None and message.session in cur.executor.sessions:
                cur.ctx.inbox.append(message)
                return True
            for prefix in self._responder_classes:
                if message.channel.startswith(prefix):
                    responder = self._responders.get(prefix)
                    if responder is None:
                        responder = self._responders[prefix] = self._responder_classes[prefix](
                            self.qubot_id, self.robot
                        )
                    responder.handle(message, self._pending_outbox)
                    return True
            self.dropped_messages += 1
            return False

    # -- the tick ----------------------------------------------------------------------------
    def tick(self) -> TickOutput:
        with self._lock:
            out = TickOutput(outbox=self._pending_outbox)
            self._pending_outbox = []
            cur = self._current
            if cur is None:
                self._step_aside()
                return out
            try:
                if not cur.started:
                    cur.started = True
                    self._emit(cur.task_id, cur.attempt, "started", detail={"kind": cur.kind})
                    cur.quiet = -1
                    cur.executor.start()
                step = cur.executor.tick()
            except Exception as exc:  # an executor bug fails its task, never the qubot
                try:
                    cur.executor.cancel()
                except Exception:
                    pass
                self._current = None
                self._finish(cur, "failed", error=f"{type(exc).__name__}: {exc}")
                out.readings, out.outbox = out.readings + cur.ctx.readings, out.outbox + cur.ctx.outbox
                return out
            out.readings.extend(cur.ctx.readings)
            out.outbox.extend(cur.ctx.outbox)
            cur.ctx.readings.clear()
            cur.ctx.outbox.clear()
            if step.done:
                self._current = None
                if step.error is not None:  # a result beside the error: what was done before it failed
                    self._finish(cur, "failed", error=step.error, result=step.result)
                else:
                    self._finish(cur, "completed", result=step.result or {})
            elif step.progress is not None or cur.quiet + 1 >= self.heartbeat_ticks:
                cur.quiet = -1
                self._emit(cur.task_id, cur.attempt, "progress", detail=step.progress, progress=_counts(cur.executor))
            cur.quiet += 1
            return out

    def _step_aside(self) -> None:
        """An idle qubot obeys a traffic directive: one granted step out of others' way."""
        traffic = self.robot.traffic
        if traffic is not None and traffic.directive is not None:
            target = traffic.directive
            if target in self.robot.world.neighbours(self.robot.cell):
                self.robot.enter(target)
            else:
                traffic.directive = None  # not a step from here: stale

    def shutdown(self) -> None:
        """Stop a running executor without any event: the mainframe requeues on liveliness."""
        with self._lock:
            if self._current is not None:
                self._current.executor.cancel()
                self._current = None

    # -- views -------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        with self._lock:
            cur = self._current
            return Snapshot(
                self.robot.cell,
                "busy" if cur else "idle",
                cur.task_id if cur else None,
                cur.executor.goal if cur else None,
            )

    def finals(self) -> list[EventOut]:
        """The final event of every attempt that ended here (the latest `MAX_FINISHED`)."""
        with self._lock:
            return list(self._finished.values())

    def drain_events(self) -> list[EventOut]:
        with self._lock:
            events, self._events = self._events, []
            return events

    # -- internals ---------------------------------------------------------------------------
    def _emit(self, task_id: str, attempt: int, event: str, **kw: Any) -> EventOut:
        ev = EventOut(task_id, attempt, event, self.robot.cell, **kw)
        self._events.append(ev)
        return ev

    def _finish(self, cur: _Running, event: str, **kw: Any) -> None:
        ev = self._emit(cur.task_id, cur.attempt, event, **kw)
        self.counts[event] += 1
        self._finished[(cur.task_id, cur.attempt)] = ev
        while len(self._finished) > MAX_FINISHED:
            self._finished.pop(next(iter(self._finished)))


def _counts(executor: Executor[Any]) -> dict[str, int] | None:
    """The executor's progress counts; a bug there costs the counts, never the task."""
    try:
        return executor.progress() or None
    except Exception:
        return None
