"""The wire contract, version 3, as pydantic models (docs/architecture.md tells the design).

Every payload on the mesh is one of these, as one UTF-8 JSON object. Reading is lenient
where the contract lets it be (unknown fields are ignored, so a newer peer can add
fields) and strict where it matters (wrong types, missing fields and out-of-range values
are rejected with the field named). `protocols/` is exported from this module.

Version 2 (from 1): TaskRecord has a field of its own for its pin, `pinned`; version 1
kept it in the first history entry's `qubot`, and a version-1 record is read with its pin
moved there (`TaskRecord._pin_from_v1`), so old ledgers and recordings still load. A task
kind's params are typed: one model per kind (`qubot_fleet.tasks.params`, registered in
`contract.tasks`), on the wire the same JSON object as before.

Version 3 (from 2): batch auctions. The mainframe asks each free qubot for its costs of
up to `BATCH_MAX` tasks in one query on `qubot/<id>/bids` (a BidRequest), answered by
one Bids holding a Bid (a cost, or a decline with its reason) per task asked. The
single-task `qubot/<id>/bid` (TaskRecord in, Bid out) is still answered by qubots, for
tools; a version-3 mainframe no longer asks it, so a version-2 qubot gets no tasks.

Version 4 (from 3): traffic (docs/traffic.md). A QubotState carries `moved_ns` (when the
qubot entered its cell), `boot_ns` (its incarnation) and a `traffic` view (the cells
granted to it, whom it waits for); qubots ask the mainframe's traffic schedule for cells
on `mainframe/traffic` (contract.traffic), and the schedule sends directives on
`qubot/<id>/traffic`. A version-3 state (no traffic fields) still reads.
"""

from __future__ import annotations

import time
from typing import Annotated, Any, Literal, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from qubot_fleet.contract.bounds import U64, U64_MAX, JsonBody, JsonObject, Text, check_json
from qubot_fleet.contract.tasks import AnyParams, BadParams, Kind, describe_validation_error, parse_params
from qubot_fleet.tasks.params import ID_PATTERN, Cell, Id, SensorName

__all__ = [
    "AWARDED_STATES",
    "BATCH_MAX",
    "CONTRACT_VERSION",
    "FINAL_STATES",
    "HELD_STATES",
    "ID_PATTERN",
    "TASK_STATES",
    "UNSUCCESSFUL_STATES",
    "Cell",
    "Id",
    "SensorName",
    "describe_validation_error",
]

CONTRACT_VERSION = 4
BATCH_MAX = 64  # tasks in one BidRequest (one batch-auction round), and bids in one Bids

Nanos = Annotated[int, Field(ge=0, le=U64_MAX, description="nanoseconds since the Unix epoch")]

FinalState = Literal["completed", "failed", "canceled"]
FINAL_STATES = frozenset(get_args(FinalState))  # also the TaskEvent kinds that end an attempt
TaskState = Literal["queued", "assigned", "underway", FinalState]
TASK_STATES: tuple[str, ...] = get_args(TaskState)
HELD_STATES = frozenset({"assigned", "underway"})  # a qubot holds the task (it may be running it)
AWARDED_STATES = frozenset(TASK_STATES) - {"queued"}  # every state a task reaches once awarded
UNSUCCESSFUL_STATES = FINAL_STATES - {"completed"}  # ended without a result: a retry may follow
QubotStatus = Literal["idle", "busy", "offline"]


def now_ns() -> int:
    """Wall-clock time in the contract's unit: integer nanoseconds since the Unix epoch."""
    return time.time_ns()


class Message(BaseModel):
    """Base of every wire message: unknown fields ignored on read, none invented on write."""

    model_config = ConfigDict(extra="ignore", frozen=False, populate_by_name=True, defer_build=True)


Params = Annotated[
    AnyParams,
    Field(description="the kind's params: one schema per kind (NavigateParams, LearnParams, ...), defaults filled in"),
]


def _typed_params(value: Any, info: ValidationInfo) -> Any:
    """The params object of the record's kind (validated before params, as declared first)."""
    kind = info.data.get("kind")
    try:
        check_json(value)
    except ValueError as exc:
        raise PydanticCustomError("task_params", "params {detail}", {"detail": str(exc)}) from None
    if kind is None:  # the kind itself is invalid (reported as such): nothing to check against
        raise PydanticCustomError("task_params", "params not checked (no valid kind)")
    try:
        return parse_params(kind, {} if value is None else value)
    except BadParams as exc:
        raise PydanticCustomError("task_params", "{detail}", {"detail": str(exc)}) from None


# ---- the contract's messages ---------------------------------------------------------


class TaskRequest(Message):
    """What a client submits; `request_id` makes a retried submit idempotent."""

    request_id: Annotated[str, Field(min_length=1, max_length=128)]
    kind: Kind
    params: Params = Field(default_factory=dict, validate_default=True)
    priority: int = Field(5, ge=0, le=9, description="0-9, higher first")
    qubot: Id | None = Field(None, description="pin the task to this qubot")

    _params = field_validator("params", mode="before")(_typed_params)


class TaskTransition(Message):
    """One step of a task's life, kept in the record so the history travels with it."""

    state: TaskState
    stamp_ns: Nanos
    qubot: Id | None = None
    attempt: int = Field(0, ge=0)
    note: str | None = None


class TaskRecord(Message):
    """A task as the mainframe keeps it: the request, where it is, and how it got there."""

    task_id: Id
    request_id: str
    kind: Kind
    params: Params = Field(default_factory=dict, validate_default=True)
    priority: int = Field(5, ge=0, le=9)
    pinned: Id | None = Field(default=None, description="the qubot the request pinned this task to (only it may bid)")
    state: TaskState
    qubot: Id | None = Field(None, description="the qubot holding the current attempt, or that ended it")
    attempts: int = Field(0, ge=0)
    created_ns: Nanos
    updated_ns: Nanos
    result: JsonObject | None = None
    error: str | None = None
    history: list[TaskTransition] = Field(default_factory=list)

    _params = field_validator("params", mode="before")(_typed_params)

    @model_validator(mode="before")
    @classmethod
    def _pin_from_v1(cls, data: Any) -> Any:
        """A version-1 record has no `pinned`: its pin is the first history entry's qubot."""
        if isinstance(data, dict) and "pinned" not in data:
            history = data.get("history")
            first = history[0] if isinstance(history, list) and history else None
            if isinstance(first, dict) and first.get("state") == "queued" and first.get("qubot") is not None:
                data = {**data, "pinned": first["qubot"]}
        return data


class TaskList(Message):
    tasks: list[TaskRecord] = Field(default_factory=list)
    stamp_ns: Nanos = Field(default_factory=now_ns)


class TaskProgress(Message):
    """How far a running attempt has got, on a `progress` TaskEvent: what `task watch`
    shows, and what keeps the mainframe's progress deadline from withdrawing it. Every
    field is optional: a kind fills in what it counts."""

    moves_done: U64 | None = Field(None, description="moves made so far in this attempt")
    moves_left: U64 | None = Field(None, description="shortest route length from here to the goal")
    episodes_done: U64 | None = Field(None, description="learning episodes finished")
    episodes: U64 | None = Field(None, description="learning episodes in all")
    readings: U64 | None = Field(None, description="sensor readings taken")


EventKind = Literal["accepted", "started", "progress", FinalState, "rejected"]


class TaskEvent(Message):
    """A qubot's report on a task it holds; the mainframe's task states follow these."""

    task_id: Id
    qubot: Id
    attempt: U64
    event: EventKind
    seq: U64 = Field(description="counts up per qubot process for its events")
    stamp_ns: Nanos
    cell: Cell | None = None
    detail: JsonObject | None = None
    result: JsonObject | None = None
    error: Text | None = None
    progress: TaskProgress | None = Field(None, description="on `progress` events: how far the attempt is")


MAX_GRANTED = 16  # cells granted to one qubot at once, beyond the one it stands on


class TrafficView(Message):
    """A qubot's side of the traffic schedule, as it stands when the state is sent."""

    report: U64 = Field(description="counts the qubot's traffic reports (requests and states) in this incarnation")
    granted: list[Cell] = Field(
        default_factory=list, max_length=MAX_GRANTED, description="cells granted to it and not yet entered"
    )
    waiting_for: Id | None = Field(None, description="the qubot holding the cell it waits for")
    wait_cell: Cell | None = Field(None, description="the cell it waits for")
    waited_ms: U64 = Field(0, description="how long it has waited for `wait_cell`")


class QubotState(Message):
    id: Id
    seq: U64 = Field(description="counts up from 0 per process start")
    stamp_ns: Nanos
    cell: Cell
    status: QubotStatus
    task_id: Id | None = None
    world: Annotated[str, Field(max_length=128)] | None = None
    goal: Cell | None = None
    kinds: list[Annotated[str, Field(max_length=64)]] = Field(
        default_factory=list, max_length=256, description="task kinds this qubot can do"
    )
    rejected: dict[str, int] = Field(
        default_factory=dict, description="inputs this qubot refused since it started, by reason"
    )
    decisions: dict[str, int] = Field(
        default_factory=dict,
        description="the decision QCU's counters since start: decisions, oracle_queries, gates, measurements, "
        "differed (planning decisions whose action was not the noise-free argmin)",
    )
    moved_ns: Nanos | None = Field(
        None, description="when the qubot entered `cell` (the move's own time): cell intervals are exact from these"
    )
    boot_ns: Nanos | None = Field(None, description="when this qubot process started: a new value is a new incarnation")
    traffic: TrafficView | None = Field(None, description="its grants and waits; absent when it runs without traffic")


class SensorReading(Message):
    qubot: Id
    sensor: SensorName
    seq: U64
    stamp_ns: Nanos
    cell: Cell
    value: float = Field(description="the sensor's raw output, in `unit`")
    unit: str = Field(max_length=32)
    field_t: float = Field(description="the magnetic field estimated from the output, tesla")
    noise_t: float = Field(ge=0.0, description="the sensor's 1-sigma noise in tesla")
    task_id: Id | None = None


class Bid(Message):
    task_id: Id
    qubot: Id
    cost: float | None = Field(
        None,
        ge=0.0,
        le=1e12,
        allow_inf_nan=False,
        description="null when declined; finite, 0 to 1e12 (a round's costs summed stay finite and exact)",
    )
    declined: bool = False
    reason: Text | None = None
    stamp_ns: Nanos = Field(default_factory=now_ns)


class BidRequest(Message):
    """One round of a batch auction, to one qubot: the tasks it is asked to price (each
    without its history: a bidder needs the task and its pin, not its past)."""

    auction: U64 = Field(description="the round's number, echoed in the reply")
    tasks: list[TaskRecord] = Field(min_length=1, max_length=BATCH_MAX)
    stamp_ns: Nanos = Field(default_factory=now_ns)


class Bids(Message):
    """A qubot's answer to a BidRequest: one Bid per task asked (a cost, or declined with
    a reason), in the request's order."""

    auction: U64
    qubot: Id
    bids: list[Bid] = Field(default_factory=list, max_length=BATCH_MAX)
    stamp_ns: Nanos = Field(default_factory=now_ns)


class Assignment(Message):
    """The mainframe's award; `op` cancel withdraws it. (task_id, attempt) makes it idempotent."""

    task: TaskRecord
    attempt: int = Field(ge=1)
    op: Literal["run", "cancel"] = "run"
    stamp_ns: Nanos = Field(default_factory=now_ns)


class Ack(Message):
    task_id: Id
    qubot: Id
    attempt: U64
    accepted: bool = True
    duplicate: bool = Field(False, description="this assignment was already held")
    reason: Text | None = None
    stamp_ns: Nanos = Field(default_factory=now_ns)


class ErrorReply(Message):
    """The payload of every zenoh `reply_err`."""

    error: str
    detail: Any = None


class LivelinessChange(Message):
    """How the recorder writes a liveliness token appearing (put) or going (delete)."""

    key: str
    kind: Literal["put", "delete"]
    stamp_ns: Nanos


class MainframeState(Message):
    """The mainframe's own heartbeat: task counts and recorder counters, for `status`."""

    seq: U64
    stamp_ns: Nanos
    fleet: str
    tasks: dict[str, int] = Field(default_factory=dict)
    qubots: list[str] = Field(default_factory=list)
    recorder: dict[str, Any] = Field(default_factory=dict)
    recording: str | None = Field(
        None, description="the MCAP file the mainframe records into now (None: not recording)"
    )
    rejected: dict[str, int] = Field(default_factory=dict)
    ledger: dict[str, Any] = Field(
        default_factory=dict, description="empty while every commit succeeds; else why not and what is held"
    )
    benched: dict[str, Nanos] = Field(
        default_factory=dict,
        description="qubots left out of auctions (missed progress deadlines or bid requests), and until when",
    )
    traffic: dict[str, int] = Field(
        default_factory=dict, description="the traffic schedule's counters: asks, grants, denials, deadlocks, ..."
    )


class QcommMessage(Message):
    """A message on `qcomm/<from>/<to>/<channel>`: quantum-channel or classical side-channel."""

    sender: Id
    receiver: Id
    channel: str = Field(max_length=128)
    session: str = Field(max_length=128, description="the protocol run this belongs to")
    seq: U64
    stamp_ns: Nanos
    body: JsonBody = Field(default_factory=dict)
    mac: str | None = Field(None, max_length=256, description="hex HMAC-SHA256 under a QKD key, when authenticated")
