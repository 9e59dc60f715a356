"""What each task kind reports when it ends: one pydantic model per kind, beside its
params model (``params.py``).

Why typed: the robot's executors build these objects and put ``model_dump()`` on the wire
(TaskEvent and TaskRecord carry the dict), so a field's name and type are written once;
the summaries and the experiments read attributes. Why ``extra="allow"``: a newer qubot
may add a field, which an older mainframe keeps in the record and shows in ``task show``
rather than dropping it. A result that fails its model (an old or hostile qubot) is the
reader's bad input: ``parse_result`` raises ``BadResult`` in one line, the dispatcher
counts and notes it and keeps the raw dict (what the qubot said is the record's
evidence), and a summary falls back to the dict's plain fields.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

__all__ = [
    "RESULTS_BY_KIND",
    "BadResult",
    "LearnResult",
    "NavigateResult",
    "QkdResult",
    "SuperdenseResult",
    "SurveyResult",
    "TaskResult",
    "TeleportResult",
    "parse_result",
]

CellList = list[int]  # [row, col]: JSON has no tuples, and a result is read back from JSON


class BadResult(ValueError):
    """A result that fails its kind's model, said in one line."""


class TaskResult(BaseModel):
    """Base of every kind's result."""

    model_config = ConfigDict(extra="allow", frozen=True, defer_build=True)


class NavigateResult(TaskResult):
    """Where the drive ended and what its decisions cost."""

    cell: CellList = Field(description="the cell the qubot ended in")
    moves: int = Field(ge=0, description="moves made")
    blocked_moves: int = Field(ge=0, description="moves into a wall or a held cell")
    oracle_queries: int = Field(ge=0, description="Grover oracle queries over all decisions")
    oracle_queries_per_move: float = Field(ge=0.0)
    classical_queries: int = Field(ge=0, description="what a classical scan of the same actions would cost")
    actions: str = Field(description="moves or waypoints")
    values: str | None = Field(default=None, description="where the action values came from")
    waits: int = Field(ge=0, description="ticks spent waiting for a cell")
    waited_s: float = Field(ge=0.0)
    directed_moves: int = Field(ge=0, description="moves the traffic desk directed")


class LearnResult(TaskResult):
    """The learnt policy's quality and the learning curve."""

    algorithm: str
    alpha: float
    episodes: int = Field(ge=1)
    seed: int
    start: CellList
    goal: CellList
    curve: list[int | float] = Field(description="moves per episode (bucket means when long)")
    curve_bucket: int = Field(ge=1)
    final_moves: int
    greedy_path_length: int | None = Field(description="None: the greedy policy does not reach the goal")
    optimum: int
    converged_episode: int | None
    policy_rollout_moves: int | None = None
    bus_pairs_used: int = 0
    elapsed_s: float = 0.0


class SurveyResult(TaskResult):
    """The readings, the background fit and the anomalies found."""

    sensor: str
    waits: int = Field(ge=0)
    waited_s: float = Field(ge=0.0)
    false_alarm: float
    threshold_sigma: float | None
    noise_t: float | None
    noise_nominal_t: float
    background: dict[str, Any] | None
    readings: list[list[int | float]] = Field(description="one row per reading: readings_columns")
    readings_columns: list[str]
    anomalies: list[dict[str, Any]]
    anomaly_cells: list[CellList]
    flagged: int = Field(ge=0)
    skipped: list[CellList]
    moves: int = Field(ge=0)
    directed_moves: int = Field(default=0, ge=0, description="moves the traffic schedule directed")
    oracle_queries: int = Field(ge=0)
    qnd_readouts: int = Field(ge=0)
    qnd_verdict: dict[str, Any]
    bus_pairs_used: int = Field(ge=0)


class QkdResult(TaskResult):
    """A BB84 run: the key's length or why there is none. An abort can come at any phase,
    so the figures of the later phases are None until that phase ran."""

    aborted: bool
    peer: str | None = None
    bits: int | None = Field(default=None, description="qubits sent")
    authenticated: bool = False
    auth_segment: str | None = None
    epsilon_sec: float | None = None
    epsilon_cor: float | None = None
    qber_tolerance: float | None = None
    arrived: int | None = Field(default=None, description="qubits Bob received")
    sifted_length: int | None = None
    sample_size: int | None = None
    qber: float | None = None
    leaked_bits: int | None = Field(default=None, description="parities Cascade disclosed")
    ec_rounds: int | None = None
    verification_tag_bits: int | None = None
    finite_key: dict[str, Any] | None = None
    final_length: int = Field(ge=0)
    key_length: int = Field(ge=0)
    reason: str | None = None
    key_id: str | None = None
    resent: int = 0


class TeleportResult(TaskResult):
    """The teleported state's fidelity as the peer measured it."""

    peer: str
    bits: list[int] = Field(default_factory=list, description="the Bell measurement's two bits")
    authenticated: bool = False
    fidelity: float = Field(ge=0.0, le=1.0 + 1e-9)
    peer_authenticated: bool = False
    peer_rejected: dict[str, Any] = Field(default_factory=dict)
    reply_authenticated: bool = False
    resent: int = 0


class SuperdenseResult(TaskResult):
    """The messages sent and what the peer decoded."""

    peer: str
    sent: list[int]
    decoded: list[int]
    lost: int = Field(ge=0)
    recovered: int = Field(ge=0)
    all_recovered: bool
    bits_per_qubit_sent: int = 2


RESULTS_BY_KIND: dict[str, type[TaskResult]] = {
    "navigate": NavigateResult,
    "learn": LearnResult,
    "survey": SurveyResult,
    "qkd": QkdResult,
    "teleport": TeleportResult,
    "superdense": SuperdenseResult,
}


def parse_result(kind: str, result: dict[str, Any]) -> TaskResult:
    """The kind's result object from a wire dict; BadResult (one line) when it fails."""
    model = RESULTS_BY_KIND.get(kind)
    if model is None:
        raise BadResult(f"no result model for task kind {kind!r}")
    try:
        return model.model_validate(result)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "result"
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise BadResult(f"{kind} result: {where}: {first['msg']}{more}") from None
