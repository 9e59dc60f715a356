"""One line a person reads for a task's result, per kind: what `--wait`, `task list` and
`task watch` print (the full result stays in `--json` and `task show`).

Why here: each kind's params model (``params.py``) names its summary as ``summarize``, so
the kind owns it, and every place that shows a result (the CLI, the demo's table) says
the same thing (``contract.tasks.result_summary``); a JSON dict cut at 100 characters told
nobody that a QKD had no key.
"""

from __future__ import annotations

from typing import Any

__all__ = ["fallback", "learn", "navigate", "plural", "qkd", "superdense", "survey", "teleport"]


def plural(n: int, word: str, many: str | None = None) -> str:
    """`1 cell`, `2 cells`: the count with its noun agreeing."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def navigate(r: dict[str, Any]) -> str:
    text = f"at {r.get('cell')} after {plural(int(r.get('moves', 0)), 'move')}"
    if r.get("oracle_queries") is not None:
        text += f", {plural(int(r['oracle_queries']), 'oracle query', 'oracle queries')}"
    if r.get("waits"):
        text += f", waited {float(r.get('waited_s', 0.0)):.1f} s"
    return text


def learn(r: dict[str, Any]) -> str:
    text = f"{r.get('algorithm', '?')}, {plural(int(r.get('episodes', 0)), 'episode')}: greedy path "
    text += f"{r.get('greedy_path_length')} moves (optimum {r.get('optimum')})"
    if r.get("converged_episode") is not None:
        text += f", optimal from episode {r['converged_episode']}"
    return text


def survey(r: dict[str, Any]) -> str:
    readings, anomalies = len(r.get("readings", [])), r.get("anomaly_cells", [])
    text = f"{plural(readings, 'reading')} ({r.get('sensor', '?')}), {plural(len(anomalies), 'anomaly', 'anomalies')}"
    return text + (f" at {', '.join(str(c) for c in anomalies[:4])}" if anomalies else "")


def qkd(r: dict[str, Any]) -> str:
    if r.get("aborted"):
        return f"no key: {r.get('reason', 'aborted')} (QBER {r.get('qber')})"
    return (
        f"key {r.get('key_length', r.get('final_length'))} bits with {r.get('peer', 'the peer')}, QBER {r.get('qber')}"
    )


def teleport(r: dict[str, Any]) -> str:
    return f"fidelity {r.get('fidelity')}"


def superdense(r: dict[str, Any]) -> str:
    sent = r.get("sent") or []
    return f"{r.get('recovered', '?')}/{plural(len(sent), 'message')} recovered, {plural(int(r.get('lost', 0)), 'qubit')} lost"


def fallback(result: dict[str, Any]) -> str:
    """A result this version does not know the shape of: its first plain fields."""
    return ", ".join(f"{k}={v}" for k, v in list(result.items())[:4] if not isinstance(v, (list, dict)))
