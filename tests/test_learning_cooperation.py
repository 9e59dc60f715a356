"""learning/cooperation.py: the one merge rule the cooperative worker and study share."""

from __future__ import annotations

import numpy as np
import pytest

from qubot_fleet.learning.cooperation import merge_stack, merge_tables, tables_of
from qubot_fleet.learning.learners import make_learner


def _copies(rng: np.random.Generator, n: int) -> list[dict[str, np.ndarray]]:
    out = []
    for _ in range(n):
        p = rng.random((5, 4))
        p /= p.sum(axis=1, keepdims=True)
        out.append({"V": rng.normal(size=5), "log_amp": 0.5 * np.log(p), "amp": np.sqrt(p[::-1].copy())})
    return out


def test_values_average_and_amplitudes_average_as_probabilities() -> None:
    copies = _copies(np.random.default_rng(2), 3)
    merged = merge_tables(copies)
    np.testing.assert_allclose(merged["V"], np.mean([c["V"] for c in copies], axis=0), rtol=1e-12)
    probs = np.mean([np.exp(2 * c["log_amp"]) for c in copies], axis=0)
    np.testing.assert_allclose(np.exp(2 * merged["log_amp"]), probs / probs.sum(axis=1, keepdims=True), rtol=1e-12)
    for name in ("log_amp", "amp"):  # the merged amplitudes are again a distribution per state
        p = np.exp(2 * merged[name]) if name == "log_amp" else merged[name] ** 2
        np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-12)
    # averaging amplitudes themselves would give another answer: the rule is not that
    assert not np.allclose(merged["amp"], np.mean([c["amp"] for c in copies], axis=0))


def test_a_copy_merged_with_itself_is_unchanged_and_axes_agree() -> None:
    (one,) = _copies(np.random.default_rng(5), 1)
    same = merge_tables([one, one, one])
    for name, table in one.items():
        np.testing.assert_allclose(same[name], table, rtol=1e-12, atol=1e-15)
    copies = _copies(np.random.default_rng(7), 4)
    for name in ("V", "log_amp", "amp"):  # the batch study stacks along axis 1, the worker along 0
        rows = np.stack([c[name] for c in copies], axis=1)
        np.testing.assert_allclose(merge_stack(name, rows, axis=1), merge_tables(copies)[name], rtol=1e-12)
    with pytest.raises(ValueError):
        merge_stack("not_a_table", rows)


def test_tables_of_a_learner_are_what_the_merge_knows() -> None:
    learner = make_learner("qrl", 9, 4, [0], 0.5)
    tables = tables_of(learner)
    assert tables and all(t.shape[0] == 9 for t in tables.values())
    merged = merge_tables([tables, tables])
    assert set(merged) == set(tables)
