"""Task executors: one module per task kind, one entry in ``EXECUTORS``.

The interface (robot.tasks.base), which a `qkd` or `teleport` executor implements too:

    class MyKind(Executor[MyKindParams]):
        params_type = MyKindParams       # the kind's model in qubot_fleet.tasks.params;
                                         # its `kind` names the kind
        def __init__(self, ctx: TaskContext, params: MyKindParams) -> None
            # at assignment; params is a valid, frozen MyKindParams (defaults filled in,
            # decoded once from the wire by the contract); raise ValueError for what this
            # qubot cannot use, e.g. a goal behind a wall (the assignment is then refused
            # with that message)
        @classmethod
        def estimate(cls, robot: Qubot, params: MyKindParams) -> Estimate
            # for bids: Estimate(start=cell or None, work=ticks); raise Decline("reason")
        def start(self) -> None          # first tick, right after the "started" event
        def tick(self) -> Step           # once per tick: Step(), Step(progress={...}),
                                         # Step.complete(result_dict) or Step.fail("why")
        def cancel(self) -> None         # stop now (join your threads)
        sessions: set[str]               # sessions whose messages go to your inbox
                                         # (default {task_id})
        goal: Cell | None                # shown in QubotState.goal

What an executor may touch is its TaskContext:

    ctx.robot      the Qubot (world, cell, MQCU with the communication QCU and the bus,
                   controller/actuator, sensors); tick() owns it while the task runs
    ctx.outbox     list[Outgoing(to, channel, session, body)]: the node publishes each as a
                   QcommMessage on qf/<fleet>/qcomm/<me>/<to>/<channel> after the tick,
                   in order, with its own per-process seq
    ctx.inbox      deque[Incoming(sender, channel, session, seq, body, mac)]: the node
                   subscribes to qf/<fleet>/qcomm/*/<me>/* and appends, before each
                   tick, every message whose session is in the executor's ``sessions``
    ctx.readings   list[SensorSample]: published as SensorReadings after the tick

Messages for no running executor go to a ``Responder`` registered in ``RESPONDERS``
under a channel prefix (the peer side of a protocol, e.g. the BB84 receiver); with no
match they are dropped and counted.  Nothing here imports zenoh: the node moves the
queues' contents on and off the mesh.

Adding a task kind: write its params model in qubot_fleet/tasks/params.py and add it to
contract.tasks.PARAMS_BY_KIND (the wire contract and `task submit`'s options follow),
write robot/tasks/<kind>.py with an Executor subclass (and a Responder if the peer must
answer), then add a loader for the class to EXECUTORS (and RESPONDERS).  QubotState.kinds and
the bids follow the registry automatically.

The registries hold loaders, not classes: an executor's module (and what it needs: the
learners, the QKD stack) is imported the first time a bid, an assignment or a message
needs it, so a qubot that never runs a kind never holds its code (docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any, TypeVar

from qubot_fleet.robot.tasks.base import (
    Decline,
    Estimate,
    Executor,
    Incoming,
    Outgoing,
    Responder,
    Step,
    TaskContext,
)
from qubot_fleet.tasks.params import (
    LearnParams,
    NavigateParams,
    QkdParams,
    SuperdenseParams,
    SurveyParams,
    TeleportParams,
)

__all__ = [
    "EXECUTORS",
    "RESPONDERS",
    "Decline",
    "Estimate",
    "Executor",
    "Incoming",
    "LazyClasses",
    "Outgoing",
    "Responder",
    "Step",
    "TaskContext",
]

T = TypeVar("T")


class LazyClasses(Mapping[str, T]):
    """A read-only name -> class mapping whose classes are imported when first looked up
    (sys.modules keeps them; this holds only the loaders, no state of its own)."""

    def __init__(self, loaders: Mapping[str, Callable[[], T]]) -> None:
        self._loaders = dict(loaders)

    def __getitem__(self, name: str) -> T:
        return self._loaders[name]()

    def __iter__(self) -> Iterator[str]:
        return iter(self._loaders)

    def __len__(self) -> int:
        return len(self._loaders)


def _navigate() -> type[Executor[Any]]:
    from qubot_fleet.robot.tasks.navigate import Navigate

    return Navigate


def _learn() -> type[Executor[Any]]:
    from qubot_fleet.robot.tasks.learn import Learn

    return Learn


def _survey() -> type[Executor[Any]]:
    from qubot_fleet.robot.tasks.survey import Survey

    return Survey


def _qkd() -> type[Executor[Any]]:
    from qubot_fleet.robot.tasks.qkd.alice import Qkd

    return Qkd


def _teleport() -> type[Executor[Any]]:
    from qubot_fleet.robot.tasks.teleport import Teleport

    return Teleport


def _superdense() -> type[Executor[Any]]:
    from qubot_fleet.robot.tasks.superdense import Superdense

    return Superdense


def _bb84() -> type[Responder]:
    from qubot_fleet.robot.tasks.qkd.alice import Bb84Responder

    return Bb84Responder


def _tele() -> type[Responder]:
    from qubot_fleet.robot.tasks.teleport import TeleportResponder

    return TeleportResponder


def _dense() -> type[Responder]:
    from qubot_fleet.robot.tasks.superdense import SuperdenseResponder

    return SuperdenseResponder


# kind -> executor class (each loader's class has that kind's params_type; a test checks)
EXECUTORS: Mapping[str, type[Executor[Any]]] = LazyClasses(
    {
        NavigateParams.kind: _navigate,
        LearnParams.kind: _learn,
        SurveyParams.kind: _survey,
        QkdParams.kind: _qkd,
        TeleportParams.kind: _teleport,
        SuperdenseParams.kind: _superdense,
    }
)

# channel prefix -> Responder class, for messages that belong to no running task
RESPONDERS: Mapping[str, type[Responder]] = LazyClasses(
    {"qrx": _bb84, "bb84.": _bb84, "tele.": _tele, "dense.": _dense}
)
