"""The cooperative merge (the paper's Fig. 2): how the copies of one learner's tables,
learned by several qubots, become the one table they all continue from.

Values (V, Q) are averaged. Amplitudes are averaged as the probabilities they stand for,
|C_a|^2, and renormalised per state, so the merged amplitudes are again a distribution
over actions (averaging the amplitudes themselves would not be). Both users apply this
rule: the real-process experiment's workers (nodes/coop_worker.py) on the tables they
send over the mesh, and the batch study (experiments/coop_study.py) on numpy rows.
"""

from __future__ import annotations

import numpy as np

from qubot_fleet.learning.learners import Learner

__all__ = ["TABLES", "merge_stack", "merge_tables", "tables_of"]

MEAN_TABLES = ("V", "Q")
LOG_AMPLITUDES = ("log_amp",)  # log|C_a|: merged as |C_a|^2, back to log
AMPLITUDES = ("amp",)  # C_a real: merged as C_a^2, back to sqrt
TABLES = (*MEAN_TABLES, *LOG_AMPLITUDES, *AMPLITUDES)  # every learner attribute that is a table


def merge_stack(name: str, stack: np.ndarray, axis: int = 0) -> np.ndarray:
    """The merge of the copies of table ``name`` stacked along ``axis``."""
    if name not in TABLES:
        raise ValueError(f"not a learner table: {name!r} (tables: {', '.join(TABLES)})")
    if name in MEAN_TABLES:
        return stack.mean(axis=axis)
    probs = np.exp(2 * stack) if name in LOG_AMPLITUDES else stack**2
    p = probs.mean(axis=axis)
    p /= p.sum(axis=-1, keepdims=True)
    return 0.5 * np.log(np.clip(p, 1e-300, None)) if name in LOG_AMPLITUDES else np.sqrt(p)


def merge_tables(copies: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The shared tables of several copies, each a name -> table mapping (as `tables_of`)."""
    return {name: merge_stack(name, np.stack([c[name] for c in copies]), axis=0) for name in copies[0]}


def tables_of(learner: Learner) -> dict[str, np.ndarray]:
    """Every table the learner keeps, for its one seed (row 0)."""
    return {
        name: np.asarray(getattr(learner, name))[0]
        for name in TABLES
        if isinstance(getattr(learner, name, None), np.ndarray)
    }
