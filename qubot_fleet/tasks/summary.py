"""One line a person reads for a task's result, per kind: what `--wait`, `task list` and
`task watch` print (the full result stays in `--json` and `task show`).

Why here: each kind's params model (``params.py``) names its summary as ``summarize``, so
the kind owns it, and every place that shows a result (the CLI, the demo's table) says
the same thing (``contract.tasks.result_summary``); a JSON dict cut at 100 characters told
nobody that a QKD had no key. Each reads its kind's result object (``results.py``); a
dict that fails its model gets ``fallback``, its plain fields as they came.
"""

from __future__ import annotations

from typing import Any

from qubot_fleet.tasks.results import (
    LearnResult,
    NavigateResult,
    QkdResult,
    SuperdenseResult,
    SurveyResult,
    TeleportResult,
)

__all__ = ["fallback", "learn", "navigate", "plural", "qkd", "superdense", "survey", "teleport"]


def plural(n: int, word: str, many: str | None = None) -> str:
    """`1 cell`, `2 cells`: the count with its noun agreeing."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def navigate(r: NavigateResult) -> str:
    text = f"at {r.cell} after {plural(r.moves, 'move')}"
    text += f", {plural(r.oracle_queries, 'oracle query', 'oracle queries')}"
    if r.waits:
        text += f", waited {r.waited_s:.1f} s"
    return text


def learn(r: LearnResult) -> str:
    text = f"{r.algorithm}, {plural(r.episodes, 'episode')}: greedy path "
    text += f"{r.greedy_path_length} moves (optimum {r.optimum})"
    if r.converged_episode is not None:
        text += f", optimal from episode {r.converged_episode}"
    return text


def survey(r: SurveyResult) -> str:
    anomalies = r.anomaly_cells
    text = f"{plural(len(r.readings), 'reading')} ({r.sensor}), {plural(len(anomalies), 'anomaly', 'anomalies')}"
    return text + (f" at {', '.join(str(c) for c in anomalies[:4])}" if anomalies else "")


def qkd(r: QkdResult) -> str:
    if r.aborted:
        return f"no key: {r.reason or 'aborted'} (QBER {r.qber})"
    return f"key {r.key_length} bits with {r.peer or 'the peer'}, QBER {r.qber}"


def teleport(r: TeleportResult) -> str:
    return f"fidelity {r.fidelity}"


def superdense(r: SuperdenseResult) -> str:
    return f"{r.recovered}/{plural(len(r.sent), 'message')} recovered, {plural(r.lost, 'qubit')} lost"


def fallback(result: dict[str, Any]) -> str:
    """A result this version does not know the shape of: its first plain fields."""
    return ", ".join(f"{k}={v}" for k, v in list(result.items())[:4] if not isinstance(v, (list, dict)))
