"""What each task kind takes: one pydantic model per kind, every parameter with its default
and its meaning, and the value types they are made of (a cell, an id, a sensor name).

Why a module of its own, at the bottom of the package: the robot's executors receive these
objects (``robot.tasks``; the robot never imports the contract), and the contract puts them
on the wire (``contract.messages``' TaskRequest and TaskRecord carry them, validated by
``contract.tasks``, which holds the one registry of kinds). So this module imports
pydantic and ``learning.base`` (the learners own their algorithm names) and nothing else of
the package; robot, contract and cli import it. ``task submit``'s options and their help
are generated from these fields (``cli.model_options``): a default or a meaning is written
here once and nowhere else.

A field whose default is None says what None means in its schema's ``unset`` (e.g. the
map's own start cell), so the CLI's help and the exported schema can show it.

The id rule (``ID_PATTERN``) lives here for the same reason: a peer is a qubot id, and this
is the lowest module that needs it; ``contract.keys`` and ``contract.messages`` import it.
Models are frozen values, and unknown fields are ignored on read like every wire message.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator

from qubot_fleet.learning.base import ALGORITHMS
from qubot_fleet.tasks import results, summary

__all__ = [
    "ID_PATTERN",
    "Amplitudes",
    "Cell",
    "Id",
    "LearnParams",
    "NavigateParams",
    "PeerParams",
    "QkdParams",
    "SensorName",
    "SuperdenseParams",
    "SurveyParams",
    "TaskParams",
    "TeleportParams",
    "is_id",
]

ID_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,62}$"
_ID_RE = re.compile(ID_PATTERN)


def is_id(value: object) -> bool:
    """True for a valid fleet, qubot or task id (so it can never widen a key expression)."""
    return isinstance(value, str) and _ID_RE.match(value) is not None


def _check_id(value: str) -> str:
    if not is_id(value):
        raise ValueError(f"{value!r} is not a valid id (must match {ID_PATTERN})")
    return value


def _check_algorithm(value: str) -> str:
    if value not in ALGORITHMS:
        raise ValueError(f"{value!r} is not one of {', '.join(ALGORITHMS)}")
    return value


Id = Annotated[str, AfterValidator(_check_id), Field(json_schema_extra={"pattern": ID_PATTERN})]
Cell = Annotated[
    tuple[Annotated[int, Field(ge=0)], Annotated[int, Field(ge=0)]],
    Field(description="grid cell [row, col], 0-based from the top-left"),
]
SensorName = Literal["squid", "hall"]
Algorithm = Annotated[str, AfterValidator(_check_algorithm), Field(json_schema_extra={"enum": list(ALGORITHMS)})]
Amplitudes = tuple[tuple[float, float], tuple[float, float]]


class TaskParams(BaseModel):
    """Base of every kind's params; ``kind`` names the kind (the registry is contract.tasks)."""

    model_config = ConfigDict(extra="ignore", frozen=True, defer_build=True)
    kind: ClassVar[str] = ""

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        """A result of this kind in one line (`tasks.summary`); a dict that fails the kind's
        result model raises (a ValueError: pydantic's), and the caller falls back."""
        return summary.fallback(result)


class NavigateParams(TaskParams):
    """Drive to a goal cell, deciding every move by Durr-Hoyer minimum finding."""

    kind: ClassVar[str] = "navigate"

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        return summary.navigate(results.NavigateResult.model_validate(result))

    goal: Cell = Field(description="the cell to reach")
    actions: Literal["moves", "waypoints"] = Field(
        default="moves",
        description="moves: one of 4 moves per decision; waypoints: every free cell within --radius is an action "
        "(Grover pays from ~740 actions, docs/quantum.md)",
    )
    radius: int = Field(
        default=4, ge=1, le=64, description="waypoint mode: the radius of the candidate cells, in moves"
    )
    patience: float = Field(
        default=30.0,
        ge=0.5,
        le=3600.0,
        description="seconds without getting closer to the goal (waiting for cells other qubots hold) before the task fails",
    )


class LearnParams(TaskParams):
    """Learn a policy on the qubot's world (QRL or a classical baseline) and keep it."""

    kind: ClassVar[str] = "learn"

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        return summary.learn(results.LearnResult.model_validate(result))

    algorithm: Algorithm = Field(default="qrl", description="the learner")
    episodes: int = Field(default=200, ge=1, le=100_000, description="training episodes")
    alpha: float = Field(default=0.05, gt=0.0, le=1.0, allow_inf_nan=False, description="learning rate, in (0, 1]")
    start: Cell | None = Field(
        default=None, description="where every episode starts", json_schema_extra={"unset": "the map's start"}
    )
    goal: Cell | None = Field(
        default=None, description="the goal to learn", json_schema_extra={"unset": "the map's goal"}
    )
    seed: int | None = Field(
        default=None, ge=0, description="random seed of the run", json_schema_extra={"unset": "drawn by the qubot"}
    )


class SurveyParams(TaskParams):
    """Visit cells in order, read a sensor at each, and find the magnetic anomalies."""

    kind: ClassVar[str] = "survey"

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        return summary.survey(results.SurveyResult.model_validate(result))

    cells: tuple[Cell, ...] = Field(min_length=1, max_length=10_000, description="the cells to visit, in order")
    sensor: SensorName = Field(default="squid", description="the sensor to read: SquidSensor or QuantumWellHallSensor")
    false_alarm: float = Field(
        default=1e-3,
        gt=0.0,
        lt=1.0,
        description="probability that a survey of a clean site raises any alarm; sets the threshold, in (0, 1)",
    )


class PeerParams(TaskParams):
    """What every communication task shares: the other qubot of the protocol."""

    peer: Id = Field(description="the other qubot's id")


class QkdParams(PeerParams):
    """BB84 key distribution with the peer, over qnet's quantum channel."""

    kind: ClassVar[str] = "qkd"

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        return summary.qkd(results.QkdResult.model_validate(result))

    bits: int = Field(
        default=8192,
        ge=16,
        le=1_000_000,
        description="qubits to send before sifting (the default leaves a key at the default tolerance and epsilons)",
    )
    qber_tolerance: float = Field(
        default=0.05,
        gt=0.0,
        le=0.11,
        allow_inf_nan=False,
        description="Q_tol, fixed before the run: abort when the sample's QBER is above it; the key length is "
        "computed at it (Tomamichel et al. 2012)",
    )
    epsilon_sec: float = Field(
        default=1e-10,
        gt=0.0,
        lt=1.0,
        description="secrecy of the final key: its distance from a uniform key independent of Eve "
        "(Tomamichel et al. 2012, Eq. 2)",
    )
    epsilon_cor: float = Field(
        default=1e-15,
        gt=0.0,
        lt=1.0,
        description="correctness of the final key: the probability that Alice's and Bob's keys differ "
        "although the verification tags matched",
    )


class TeleportParams(PeerParams):
    """Teleport one qubit state to the peer over a Bell pair and two classical bits."""

    kind: ClassVar[str] = "teleport"

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        return summary.teleport(results.TeleportResult.model_validate(result))

    state: Amplitudes = Field(
        description="the qubit's two complex amplitudes ([re, im] pairs on the wire), normalised on use"
    )

    @field_validator("state")
    @classmethod
    def _nonzero(cls, v: Amplitudes) -> Amplitudes:
        if sum(x * x for pair in v for x in pair) <= 1e-18:
            raise ValueError("state must not be the zero vector")
        return v


class SuperdenseParams(PeerParams):
    """Send 2-bit messages to the peer, one qubit each (superdense coding)."""

    kind: ClassVar[str] = "superdense"

    @classmethod
    def summarize(cls, result: dict[str, Any]) -> str:
        return summary.superdense(results.SuperdenseResult.model_validate(result))

    messages: tuple[Annotated[int, Field(ge=0, le=3)], ...] = Field(
        default=(0, 1, 2, 3),
        min_length=1,
        max_length=1000,
        description="2-bit messages (0-3), one qubit sent per message",
    )
