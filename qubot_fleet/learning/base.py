"""What every learner shares: the algorithm names, their default hyperparameters, the
per-seed random streams, and the interface (``Learner``) with its TD(0) value part.

The learner families (``qrl``, ``qrl_grover``, ``classical``) build on this module and
never on each other; ``learners.make_learner`` is the one place that knows them all.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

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
ALGORITHMS: tuple[str, ...] = tuple(DEFAULT_HYPER)  # the learners' names: one entry each above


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

    def __init__(self, seeds: Sequence[int], salt: int | None = None) -> None:
        """salt: None for the learner's own stream; another number gives each seed a
        second, independent stream (the environment's slip draws use salt 1)."""
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("need at least one seed")
        self._gens = [np.random.default_rng(s if salt is None else [s, int(salt)]) for s in self.seeds]
        self._buf = np.stack([g.random(self.BLOCK) for g in self._gens])
        self._pos = np.zeros(len(self._gens), dtype=np.int64)
        self._headroom = self.BLOCK  # BLOCK - max(pos): calls that cannot need a refill

    def __len__(self) -> int:
        return len(self._gens)

    def uniform(self, idx: np.ndarray, k: int) -> np.ndarray:
        """(len(idx), k) uniforms in [0, 1), row i from seed idx[i]'s own stream."""
        if len(idx) == 0:
            return np.empty((0, k))
        if k > self.BLOCK:
            raise ValueError(f"at most {self.BLOCK} uniforms per call, asked for {k}")
        pos = self._pos[idx]
        self._headroom -= k
        if self._headroom < 0:  # some row may run out: check (once per many calls)
            if pos.max() + k > self.BLOCK:
                for i in idx[pos + k > self.BLOCK]:  # refill: keep the unread tail, append fresh numbers
                    tail = self._buf[i, self._pos[i] :]
                    self._buf[i] = np.concatenate([tail, self._gens[i].random(self.BLOCK - tail.size)])
                    self._pos[i] = 0
                pos = self._pos[idx]
            self._headroom = self.BLOCK - max(int(self._pos.max()), int(pos.max()) + k)
        self._pos[idx] = pos + k
        flat = idx * self.BLOCK + pos
        if k == 1:
            return self._buf.take(flat)[:, None]
        return self._buf.take(flat[:, None] + np.arange(k))


# Row helpers over the (short) action axis.  Why not x.max(axis=1) and friends: numpy's
# reductions along a last axis of length 4 cost 5-20x more than a few whole-column
# operations at the batch sizes used here, and these helpers combine the columns in
# the same left-to-right order, so the results are bit-identical.


def _row_max(x: np.ndarray) -> np.ndarray:
    m = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        np.maximum(m, x[:, j], out=m)
    return m


def _row_sum(x: np.ndarray) -> np.ndarray:
    m = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        m += x[:, j]
    return m


def _row_logaddexp(x: np.ndarray) -> np.ndarray:
    """log(sum(exp(x))) per row, as np.logaddexp.reduce(x, axis=1) computes it."""
    m = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        np.logaddexp(m, x[:, j], out=m)
    return m


def _sample(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF sampling of one action per row of probabilities p (rows sum to 1).

    The action is the first index whose cumulative probability exceeds u, i.e. the
    number of cumulative sums (all but the last) that are <= u; the last action is
    reachable whatever the rounding.
    """
    cdf = p[:, 0].copy()
    out = np.zeros(p.shape[0], dtype=np.int64)
    for j in range(1, p.shape[1]):
        out += cdf <= u
        cdf += p[:, j]
    return out


def _argmax_random_ties(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise argmax breaking exact ties with the uniforms u (shape like x)."""
    best = x == _row_max(x)[:, None]
    return np.argmax(np.where(best, u + 1.0, 0.0), axis=1)


def _rows(table: np.ndarray, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
    """table[idx, s] of a (B, S, A) table: (n, A) rows by one flat take, about a quarter
    of a 2-D fancy gather's cost at these sizes (the same numbers)."""
    return table.reshape(-1, table.shape[2]).take(idx * table.shape[1] + s, axis=0)


def _set_rows(table: np.ndarray, idx: np.ndarray, s: np.ndarray, rows: np.ndarray) -> None:
    """table[idx, s] = rows, through the same flat view (a contiguous table's reshape is a
    view; another's would be a copy, and the write would be lost)."""
    if not table.flags.c_contiguous:
        raise ValueError("a learner's table must be C-contiguous")
    table.reshape(-1, table.shape[2])[idx * table.shape[1] + s] = rows


def per_row(value: float | Sequence[float], n: int, name: str) -> np.ndarray:
    """One number per row (broadcast), so a sweep of a hyperparameter runs as one batch."""
    try:
        return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except ValueError:
        raise ValueError(f"{name} must be one number or one per seed ({n}), got {value!r}") from None


class Learner:
    """Shared shape and V table; subclasses implement the action part."""

    name = "learner"

    def __init__(
        self, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float], gamma: float
    ) -> None:
        self.rng = SeedStreams(seeds)
        self.n_seeds = len(self.rng)
        alphas = per_row(alpha, self.n_seeds, "alpha")  # a whole alpha sweep runs as one batch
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

    def update(
        self, idx: np.ndarray, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray, done: np.ndarray
    ) -> None:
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


class ValueLearner(Learner):
    """The TD(0) state-value part shared by both QRL rules."""

    def __init__(
        self, n_states: int, n_actions: int, seeds: Sequence[int], alpha: float | Sequence[float], gamma: float
    ) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        self.V = np.zeros((self.n_seeds, self.n_states))

    def _td(self, idx: np.ndarray, s: np.ndarray, r: np.ndarray, s2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """V(s) <- V(s) + alpha delta, delta = r + gamma V(s') - V(s) (before the update);
        returns delta and r + V(s') (after it), what the two action rules read.

        Both V reads are one flat take each: a rule that needs delta too (qrl-grover-aa)
        does not gather V again."""
        # V(goal) stays 0: episodes end on entering the goal, so it is never updated
        # (train refuses start == goal), and V[s2] needs no terminal mask.
        flat = self.V.reshape(-1)  # a view: V is C-contiguous (made here, never replaced)
        base = idx * self.n_states
        fs, fs2 = base + s, base + s2
        v, v2 = flat.take(fs), flat.take(fs2)
        delta = r + self.gamma * v2 - v
        new = v + self.alpha[idx] * delta
        flat[fs] = new
        # The pseudocode updates V(s) first, so a blocked move (s' = s) sees the new V;
        # each row is one seed, so no other row's write can touch V(s') of this one.
        return delta, r + np.where(s2 == s, new, v2)

    def _td_update(self, idx: np.ndarray, s: np.ndarray, r: np.ndarray, s2: np.ndarray, done: np.ndarray) -> np.ndarray:
        """The TD(0) step; returns r + V(s') for the action rule."""
        return self._td(idx, s, r, s2)[1]

    def values(self) -> np.ndarray:
        return self.V.copy()
