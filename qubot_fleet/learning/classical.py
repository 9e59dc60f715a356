"""The classical baselines: Q-learning and SARSA with epsilon-greedy or softmax
(Boltzmann) exploration, on one Q table per seed."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qubot_fleet.learning.base import (
    DEFAULT_HYPER,
    EXPLORATIONS,
    Learner,
    _argmax_random_ties,
    _row_max,
    _row_sum,
    _rows,
    _sample,
    per_row,
)


class _QTable(Learner):
    """Q table with epsilon-greedy or softmax exploration."""

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        seeds: Sequence[int],
        alpha: float | Sequence[float],
        gamma: float = DEFAULT_HYPER["q-learning"]["gamma"],
        exploration: str = "epsilon",
        epsilon: float | Sequence[float] = DEFAULT_HYPER["q-learning"]["epsilon"],
        tau: float | Sequence[float] = DEFAULT_HYPER["q-learning"]["tau"],
    ) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        if exploration not in EXPLORATIONS:
            raise ValueError(f"unknown exploration {exploration!r}; expected one of {EXPLORATIONS}")
        # one per row, so a sweep of epsilon or tau runs as one batch
        self.epsilon = per_row(epsilon, self.n_seeds, "epsilon")
        self.tau = per_row(tau, self.n_seeds, "tau")
        if not np.all((self.epsilon >= 0.0) & (self.epsilon <= 1.0)):
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
        if not np.all(np.isfinite(self.tau) & (self.tau > 0)):
            raise ValueError(f"tau (softmax temperature) must be > 0, got {tau!r}")
        self.exploration = exploration
        self.name = f"{self.name}-softmax" if exploration == "softmax" else self.name
        self.Q = np.zeros((self.n_seeds, self.n_states, self.n_actions))

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        q = _rows(self.Q, idx, s)
        u = self.rng.uniform(idx, 2 + self.n_actions)
        if self.exploration == "softmax":
            z = (q - _row_max(q)[:, None]) / self.tau[idx][:, None]
            p = np.exp(z)
            p /= _row_sum(p)[:, None]
            return _sample(p, u[:, 0])
        greedy = _argmax_random_ties(q, u[:, 2:])
        explore = u[:, 0] < self.epsilon[idx]
        random_a = np.minimum((u[:, 1] * self.n_actions).astype(np.int64), self.n_actions - 1)
        return np.where(explore, random_a, greedy)

    def values(self) -> np.ndarray:
        return self.Q.max(axis=2)

    def table(self) -> np.ndarray:
        return self.Q.copy()

    def _scores(self, rows: np.ndarray | slice) -> np.ndarray:
        return self.Q[rows]


class QLearning(_QTable):
    """Off-policy TD control: Q(s,a) += alpha (r + gamma max_a' Q(s',a') - Q(s,a))."""

    name = "q-learning"

    def update(self, idx, s, a, r, s2, done) -> None:
        nxt = _row_max(_rows(self.Q, idx, s2))  # Q(goal, .) stays 0 (never updated)
        self.Q[idx, s, a] += self.alpha[idx] * (r + self.gamma * nxt - self.Q[idx, s, a])


class Sarsa(_QTable):
    """On-policy TD control: the next action is chosen now and then taken."""

    name = "sarsa"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._pending = np.full(self.n_seeds, -1, dtype=np.int64)

    def begin_episode(self, idx: np.ndarray) -> None:
        self._pending[idx] = -1

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        out = self._pending[idx].copy()
        fresh = out < 0
        if fresh.any():
            out[fresh] = super().act(idx[fresh], s[fresh])
        return out

    def update(self, idx, s, a, r, s2, done) -> None:
        a2 = np.zeros(len(idx), dtype=np.int64)
        live = ~done
        if live.any():
            a2[live] = super().act(idx[live], s2[live])
        nxt = self.Q[idx, s2, a2]  # Q(goal, .) stays 0 (never updated)
        self.Q[idx, s, a] += self.alpha[idx] * (r + self.gamma * nxt - self.Q[idx, s, a])
        self._pending[idx] = np.where(done, -1, a2)
