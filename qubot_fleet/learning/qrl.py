"""The paper's QRL rule (Sec. 3.3): collapse the action register to act,
multiply the chosen amplitude by exp(lambda (r + V(s'))) to reinforce it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qubot_fleet.learning.base import DEFAULT_HYPER, ValueLearner, _row_logaddexp, _rows, _sample, _set_rows, per_row


class QRL(ValueLearner):
    """The paper's QRL: collapse to act, exp(lambda (r + V(s'))) to reinforce."""

    name = "qrl"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        seeds: Sequence[int],
        alpha: float | Sequence[float],
        gamma: float = DEFAULT_HYPER["qrl"]["gamma"],
        lam: float | Sequence[float] = DEFAULT_HYPER["qrl"]["lam"],
    ) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        self.lam = per_row(lam, self.n_seeds, "lam")  # one per row: a lambda sweep is one batch
        if not np.all(np.isfinite(self.lam) & (self.lam > 0)):
            raise ValueError(f"lam (lambda) must be > 0, got {lam!r}")
        # log|C_a|, uniform start: |C_a| = 1/sqrt(N_a).
        self.log_amp = np.full((self.n_seeds, self.n_states, self.n_actions), -0.5 * np.log(self.n_actions))

    def probabilities(self, idx: np.ndarray | slice = slice(None), s: np.ndarray | slice = slice(None)) -> np.ndarray:
        return np.exp(2.0 * self.log_amp[idx, s])

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        u = self.rng.uniform(idx, 1)[:, 0]
        return _sample(np.exp(2.0 * _rows(self.log_amp, idx, s)), u)

    def update(self, idx, s, a, r, s2, done) -> None:
        target = self._td_update(idx, s, r, s2, done)
        row = _rows(self.log_amp, idx, s)  # (n, A) copy
        row[np.arange(len(idx)), a] += self.lam[idx] * target
        # Renormalise sum |C_a|^2 = 1 in log space (a stable log-sum-exp).
        row -= 0.5 * _row_logaddexp(2.0 * row)[:, None]
        _set_rows(self.log_amp, idx, s, row)

    def table(self) -> np.ndarray:
        return np.exp(2.0 * self.log_amp)

    def _scores(self, rows: np.ndarray | slice) -> np.ndarray:
        return self.log_amp[rows]

    def amplitudes(self) -> np.ndarray:
        """C_a (real, positive): (B, S, A)."""
        return np.exp(self.log_amp)
