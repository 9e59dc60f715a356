"""Learners with one interface, each vectorised across a batch of seeds.

Why a batch: the paper's Fig. 4 is a curve over many runs; running 20 seeds as one
numpy pass makes the whole sweep take seconds.  Every table has a leading seed axis:
``(B, S, A)`` for amplitudes or Q values, ``(B, S)`` for state values.

Why one random stream per seed: seed ``k`` gives the same run whether it is trained
alone (``train(..., seed=k)``) or as one member of a batch, because a seed only draws
from its own Generator and only while its own episode is running.

The interface (all array arguments are for the seeds listed in ``idx``):

* ``act(idx, s) -> a``: choose actions in states ``s`` (explores).
* ``update(idx, s, a, r, s2, done)``: learn from one transition each.
* ``begin_episode(idx)``: forget per-episode state (SARSA's pending action).
* ``greedy() -> (B, S)``: the greedy action per state; ``values() -> (B, S)``;
  ``table() -> (B, S, A)``: what the learner keeps per action (|C_a|^2 or Q).

Algorithms:

* ``qrl``: the paper's rule.  The action register of each state is sum_a C_a |a>;
  acting measures it (probability |C_a|^2, the register collapses to |a>).
  V(s) <- V(s) + alpha (r + gamma V(s') - V(s)); C_a <- exp(lambda (r + V(s'))) C_a,
  renormalised.  The C_a stay real and positive, so they are kept as log|C_a|.
* ``qrl-grover``: the 2008 rule (Dong, Chen, Li, Tarn).  Same V update; the chosen
  action is amplified by L = int(k (r + V(s'))) Grover iterations U_{a0} U_a,
  L clipped to [0, grover_iterations_cap(N_a)], through qubot_fleet.quantum.grover.
* ``qrl-grover-aa``: amplification about the register's current state with the cap
  from the chosen action's amplitude, and demotion on a negative TD error
  (``grover_learners.QRLGroverAA`` says why each choice).
* ``q-learning`` and ``sarsa``: the classical baselines, with epsilon-greedy or
  softmax (Boltzmann) exploration.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = [
    "ALGORITHMS",
    "EXPLORATIONS",
    "DEFAULT_HYPER",
    "Learner",
    "QRL",
    "QRLGrover",
    "QRLGroverAA",
    "QLearning",
    "Sarsa",
    "SeedStreams",
    "make_learner",
    "parse_algorithm",
]

ALGORITHMS: tuple[str, ...] = ("qrl", "qrl-grover", "qrl-grover-aa", "q-learning", "sarsa")
EXPLORATIONS: tuple[str, ...] = ("epsilon", "softmax")

# Defaults per algorithm (alpha is always passed explicitly); the same for every seed
# and map.  lam = 1.0 from a sweep of 0.01 ... 3 on the shipped map (docs/learning.md); k,
# epsilon and tau are common textbook-scale values, not tuned.
DEFAULT_HYPER: dict[str, dict[str, float]] = {
    "qrl": {"gamma": 0.99, "lam": 1.0},
    "qrl-grover": {"gamma": 0.99, "k": 0.05},
    "qrl-grover-aa": {"gamma": 0.99, "k": 0.25},
    "q-learning": {"gamma": 0.99, "epsilon": 0.1, "tau": 2.0},
    "sarsa": {"gamma": 0.99, "epsilon": 0.1, "tau": 2.0},
}


def parse_algorithm(name: str, exploration: str | None = None) -> tuple[str, str | None]:
    """Split ``"q-learning-softmax"`` into ("q-learning", "softmax"); validate both parts.

    The quantum learners take no exploration (measurement is their exploration).
    """
    base, explore = name, exploration
    for e in EXPLORATIONS:
        if name.endswith("-" + e) and name[: -len(e) - 1] in ("q-learning", "sarsa"):
            base = name[: -len(e) - 1]
            if explore is not None and explore != e:
                raise ValueError(f"algorithm {name!r} contradicts exploration={exploration!r}")
            explore = e
    if base not in ALGORITHMS:
        names = list(ALGORITHMS) + [f"{b}-softmax" for b in ("q-learning", "sarsa")]
        raise ValueError(f"unknown algorithm {name!r}; expected one of {', '.join(names)}")
    if base.startswith("qrl"):
        if explore is not None:
            raise ValueError(f"{base} explores by measurement; exploration={explore!r} does not apply")
        return base, None
    explore = explore or "epsilon"
    if explore not in EXPLORATIONS:
        raise ValueError(f"unknown exploration {explore!r}; expected one of {EXPLORATIONS}")
    return base, explore


class SeedStreams:
    """One numpy Generator per seed; draws only for the seeds asked about.

    Uniforms are drawn from each Generator in blocks and handed out in order, so a
    seed's stream depends only on how many numbers that seed consumed (never on the
    other seeds in the batch), while a step costs one vectorised gather.
    """

    BLOCK = 4096

    def __init__(self, seeds: Sequence[int]) -> None:
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("need at least one seed")
        self._gens = [np.random.default_rng(s) for s in self.seeds]
        self._buf = np.stack([g.random(self.BLOCK) for g in self._gens])
        self._pos = np.zeros(len(self._gens), dtype=np.int64)

    def __len__(self) -> int:
        return len(self._gens)

    def uniform(self, idx: np.ndarray, k: int) -> np.ndarray:
        """(len(idx), k) uniforms in [0, 1), row i from seed idx[i]'s own stream."""
        if len(idx) == 0:
            return np.empty((0, k))
        if k > self.BLOCK:
            raise ValueError(f"at most {self.BLOCK} uniforms per call, asked for {k}")
        pos = self._pos[idx]
        if pos.max() + k > self.BLOCK:
            for i in idx[pos + k > self.BLOCK]:  # refill: keep the unread tail, append fresh numbers
                tail = self._buf[i, self._pos[i]:]
                self._buf[i] = np.concatenate([tail, self._gens[i].random(self.BLOCK - tail.size)])
                self._pos[i] = 0
            pos = self._pos[idx]
        self._pos[idx] = pos + k
        flat = idx * self.BLOCK + pos
        if k == 1:
            return np.take(self._buf, flat)[:, None]
        return np.take(self._buf, flat[:, None] + np.arange(k))


def _sample(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF sampling of one action per row of probabilities p (rows sum to 1)."""
    cdf = np.cumsum(p, axis=1)
    cdf[:, -1] = np.inf  # rounding must never make the last action unreachable
    return np.argmax(cdf > u[:, None], axis=1)


def _argmax_random_ties(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise argmax breaking exact ties with the uniforms u (shape like x)."""
    best = x == x.max(axis=1, keepdims=True)
    return np.argmax(np.where(best, u + 1.0, 0.0), axis=1)


class Learner:
    """Shared shape and V table; subclasses implement the action part."""

    name = "learner"

    def __init__(self, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float], gamma: float) -> None:
        self.rng = SeedStreams(seeds)
        self.n_seeds = len(self.rng)
        try:
            # One stepsize per row, so a whole alpha sweep can run as one batch.
            alphas = np.broadcast_to(np.asarray(alpha, dtype=float), (self.n_seeds,)).copy()
        except ValueError:
            raise ValueError(f"alpha must be one number or one per seed ({self.n_seeds}), got {alpha!r}") from None
        if not np.all((alphas > 0.0) & (alphas <= 1.0)):
            raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        self.n_states = int(n_states)
        self.n_actions = int(n_actions)
        self.alpha = alphas
        self.gamma = float(gamma)

    def begin_episode(self, idx: np.ndarray) -> None:
        """Nothing to forget by default."""

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def update(self, idx: np.ndarray, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray, done: np.ndarray) -> None:
        raise NotImplementedError

    def table(self) -> np.ndarray:
        raise NotImplementedError

    def values(self) -> np.ndarray:
        raise NotImplementedError

    def _scores(self, rows: np.ndarray | slice) -> np.ndarray:
        """Per-action numbers whose argmax is the greedy action, for some rows: (n, S, A)."""
        return self.table()[rows]

    def greedy(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Greedy action per state (first action on ties): (B, S), or (len(rows), S)."""
        return np.argmax(self._scores(slice(None) if rows is None else rows), axis=2)


class _ValueLearner(Learner):
    """The TD(0) state-value part shared by both QRL rules."""

    def __init__(self, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float], gamma: float) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        self.V = np.zeros((self.n_seeds, self.n_states))

    def _td_update(self, idx: np.ndarray, s: np.ndarray, r: np.ndarray, s2: np.ndarray, done: np.ndarray) -> np.ndarray:
        """V(s) <- V(s) + alpha (r + gamma V(s') - V(s)); returns r + V(s') for the action rule."""
        # V(goal) stays 0: episodes end on entering the goal, so it is never updated
        # (train refuses start == goal), and V[s2] needs no terminal mask.
        v = self.V[idx, s]
        self.V[idx, s] = v + self.alpha[idx] * (r + self.gamma * self.V[idx, s2] - v)
        # The pseudocode updates V(s) first, so a blocked move (s' = s) sees the new V.
        return r + self.V[idx, s2]

    def values(self) -> np.ndarray:
        return self.V.copy()


class QRL(_ValueLearner):
    """The paper's QRL: collapse to act, exp(lambda (r + V(s'))) to reinforce."""

    name = "qrl"

    def __init__(self, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float], gamma: float = 0.99, lam: float = 1.0) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        if not np.isfinite(lam) or lam <= 0:
            raise ValueError(f"lam (lambda) must be > 0, got {lam!r}")
        self.lam = float(lam)
        # log|C_a|, uniform start: |C_a| = 1/sqrt(N_a).
        self.log_amp = np.full((self.n_seeds, self.n_states, self.n_actions), -0.5 * np.log(self.n_actions))

    def probabilities(self, idx: np.ndarray | slice = slice(None), s: np.ndarray | slice = slice(None)) -> np.ndarray:
        return np.exp(2.0 * self.log_amp[idx, s])

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        u = self.rng.uniform(idx, 1)[:, 0]
        return _sample(np.exp(2.0 * self.log_amp[idx, s]), u)

    def update(self, idx, s, a, r, s2, done) -> None:
        target = self._td_update(idx, s, r, s2, done)
        row = self.log_amp[idx, s]  # (n, A) copy
        row[np.arange(len(idx)), a] += self.lam * target
        # Renormalise sum |C_a|^2 = 1 in log space (a stable log-sum-exp).
        row -= 0.5 * np.logaddexp.reduce(2.0 * row, axis=1)[:, None]
        self.log_amp[idx, s] = row

    def table(self) -> np.ndarray:
        return np.exp(2.0 * self.log_amp)

    def _scores(self, rows: np.ndarray | slice) -> np.ndarray:
        return self.log_amp[rows]

    def amplitudes(self) -> np.ndarray:
        """C_a (real, positive): (B, S, A)."""
        return np.exp(self.log_amp)


class _QTable(Learner):
    """Q table with epsilon-greedy or softmax exploration."""

    def __init__(self, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float], gamma: float = 0.99,
                 exploration: str = "epsilon", epsilon: float = 0.1, tau: float = 2.0) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        if exploration not in EXPLORATIONS:
            raise ValueError(f"unknown exploration {exploration!r}; expected one of {EXPLORATIONS}")
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
        if not np.isfinite(tau) or tau <= 0:
            raise ValueError(f"tau (softmax temperature) must be > 0, got {tau!r}")
        self.exploration = exploration
        self.epsilon = float(epsilon)
        self.tau = float(tau)
        self.name = f"{self.name}-softmax" if exploration == "softmax" else self.name
        self.Q = np.zeros((self.n_seeds, self.n_states, self.n_actions))

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        q = self.Q[idx, s]
        u = self.rng.uniform(idx, 2 + self.n_actions)
        if self.exploration == "softmax":
            z = (q - q.max(axis=1, keepdims=True)) / self.tau
            p = np.exp(z)
            p /= p.sum(axis=1, keepdims=True)
            return _sample(p, u[:, 0])
        greedy = _argmax_random_ties(q, u[:, 2:])
        explore = u[:, 0] < self.epsilon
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
        nxt = self.Q[idx, s2].max(axis=1)  # Q(goal, .) stays 0 (never updated)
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
        if np.any(fresh):
            out[fresh] = super().act(idx[fresh], s[fresh])
        return out

    def update(self, idx, s, a, r, s2, done) -> None:
        a2 = np.zeros(len(idx), dtype=np.int64)
        live = ~done
        if np.any(live):
            a2[live] = super().act(idx[live], s2[live])
        nxt = self.Q[idx, s2, a2]  # Q(goal, .) stays 0 (never updated)
        self.Q[idx, s, a] += self.alpha[idx] * (r + self.gamma * nxt - self.Q[idx, s, a])
        self._pending[idx] = np.where(done, -1, a2)


def make_learner(algorithm: str, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float],
                 exploration: str | None = None, **hyper: float) -> Learner:
    """Build a learner by name (``qrl``, ``qrl-grover``, ``q-learning[-softmax]``, ``sarsa[-softmax]``).

    ``hyper`` overrides DEFAULT_HYPER (gamma; lam for qrl; k for qrl-grover; epsilon and
    tau for the baselines).  Unknown hyperparameters are an error, not ignored.
    """
    base, explore = parse_algorithm(algorithm, exploration)
    params = dict(DEFAULT_HYPER[base])
    unknown = set(hyper) - set(params)
    if unknown:
        raise ValueError(f"{base} takes no hyperparameter(s) {sorted(unknown)}; it takes {sorted(params)}")
    params.update({k: float(v) for k, v in hyper.items()})
    if base == "qrl":
        return QRL(n_states, n_actions, seeds, alpha, **params)
    if base in ("qrl-grover", "qrl-grover-aa"):
        from qubot_fleet.learning import grover_learners  # below this module (it subclasses _ValueLearner)

        cls_g = grover_learners.QRLGrover if base == "qrl-grover" else grover_learners.QRLGroverAA
        return cls_g(n_states, n_actions, seeds, alpha, **params)
    cls = QLearning if base == "q-learning" else Sarsa
    return cls(n_states, n_actions, seeds, alpha, exploration=explore, **params)


def __getattr__(name: str):
    """QRLGrover and QRLGroverAA live in grover_learners (one job per module); they
    stay importable from here, loaded on first use so neither module imports the other
    while it is being initialised."""
    if name in ("QRLGrover", "QRLGroverAA"):
        from qubot_fleet.learning import grover_learners

        return getattr(grover_learners, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
