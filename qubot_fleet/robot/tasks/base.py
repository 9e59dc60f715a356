"""The executor interface every task kind implements (see the package docstring)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, TypeVar

from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.sensors import SensorSample
from qubot_fleet.tasks.params import TaskParams
from qubot_fleet.world.grid import Cell

__all__ = ["Decline", "Estimate", "Executor", "Incoming", "Outgoing", "Responder", "Step", "TaskContext"]

P = TypeVar("P", bound=TaskParams)


class Decline(Exception):
    """Raised by ``Executor.estimate`` when this qubot cannot do the task; the text is the reason."""


@dataclass(frozen=True)
class Estimate:
    """Where the task starts (None: right here) and its work after getting there, in ticks."""

    start: Cell | None
    work: float


@dataclass(frozen=True)
class Outgoing:
    """A message for another qubot: published by the node on qcomm/<me>/<to>/<channel>."""

    to: str
    channel: str
    session: str
    body: dict[str, Any]
    mac: str | None = None  # hex HMAC-SHA256 for QcommMessage.mac (robot.comms_keys)


@dataclass(frozen=True)
class Incoming:
    """A message from another qubot, as the node received it on qcomm/<from>/<me>/<channel>."""

    sender: str
    channel: str
    session: str
    seq: int
    body: dict[str, Any]
    mac: str | None = None


@dataclass
class TaskContext:
    """What an executor may touch: the robot and three queues the node empties or fills.

    outbox:   append Outgoing; the node publishes them after the tick, in order.
    inbox:    the node appends Incoming whose session is in the executor's ``sessions``
              (before the tick); the executor pops them.
    readings: append SensorSample; the node publishes them as SensorReadings.
    """

    qubot_id: str
    robot: Qubot
    task_id: str
    attempt: int
    tick_hz: float = 10.0  # the node's tick rate: executors turn seconds into ticks with it
    outbox: list[Outgoing] = field(default_factory=list)
    inbox: deque[Incoming] = field(default_factory=deque)
    readings: list[SensorSample] = field(default_factory=list)


@dataclass
class Step:
    """What one tick produced: nothing yet, progress, or the end (result or error)."""

    done: bool = False
    result: dict[str, Any] | None = None
    error: str | None = None
    progress: dict[str, Any] | None = None

    @classmethod
    def complete(cls, result: dict[str, Any]) -> Step:
        return cls(done=True, result=result)

    @classmethod
    def fail(cls, error: str, result: dict[str, Any] | None = None) -> Step:
        """The end with an error; `result` says what was done before it (kept beside the error)."""
        return cls(done=True, error=error, result=result)


class Executor(Generic[P]):
    """One running task.  Subclasses set ``params_type`` (their kind's params model, which
    names the kind) and implement estimate/tick.

    Lifecycle, all on the node's tick thread: ``__init__`` (at assignment: raise
    ValueError for params this qubot cannot use, e.g. a goal behind a wall; the params are
    already a valid object of ``params_type``, defaults filled in), ``start()`` (first
    tick, after the "started" event), then ``tick()`` once per tick until it returns a
    done Step, or ``cancel()`` (after which tick is never called again).  ``tick`` must
    return quickly (well under one tick period); long computation belongs on a thread the
    executor owns and polls.
    """

    params_type: ClassVar[type[TaskParams]] = TaskParams

    def __init__(self, ctx: TaskContext, params: P) -> None:
        self.ctx = ctx
        self.params = params

    @classmethod
    def estimate(cls, robot: Qubot, params: P) -> Estimate:
        """Cost basis for a bid; raise Decline(reason) when this qubot cannot do it."""
        raise NotImplementedError

    @property
    def sessions(self) -> set[str]:
        """Protocol sessions whose incoming messages this executor wants (default: its task id)."""
        return {self.ctx.task_id}

    @property
    def goal(self) -> Cell | None:
        """The cell this task is heading for, for QubotState.goal (None if none)."""
        return None

    def progress(self) -> dict[str, int]:
        """How far it is, as TaskProgress fields (moves_done, episodes_done, ...): sent on
        every progress event, the runtime's heartbeats included. Default: nothing counted."""
        return {}

    def start(self) -> None:
        """Called once, on the first tick."""

    def tick(self) -> Step:
        raise NotImplementedError

    def cancel(self) -> None:
        """Stop work now (threads included); no more ticks follow."""


class Responder:
    """Answers messages that belong to no running task (the peer side of a protocol).

    Registered in ``RESPONDERS`` by channel prefix (e.g. "bb84."); ``handle`` runs on
    the tick thread and may append to ``outbox``.  It must not move the robot.
    """

    def __init__(self, qubot_id: str, robot: Qubot) -> None:
        self.qubot_id = qubot_id
        self.robot = robot

    def handle(self, message: Incoming, outbox: list[Outgoing]) -> None:
        raise NotImplementedError
