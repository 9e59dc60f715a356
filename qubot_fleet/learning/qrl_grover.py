"""The Grover-iteration QRL rules: the 2008 rule as written, and amplification from the
register's current state.

Why a module of their own: both keep real amplitudes and go through
``qubot_fleet.quantum.grover.amplify``; the shared TD(0) part, the sampling and the
seed streams are in ``learners`` (``make_learner`` builds these by name).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qubot_fleet.learning.base import DEFAULT_HYPER, ValueLearner, _rows, _sample, _set_rows, per_row
from qubot_fleet.quantum.grover import amplify, grover_iterations_cap

__all__ = ["QRLGrover", "QRLGroverAA", "amplify_about_self", "grover_once_uniform"]


# Closed forms of the two amplifications the rules run on every step.  Why not always
# ``amplify``: it is general (complex, any reflection axis, broadcasting, checks) and
# was half of the QRL study's CPU; these are the same maps for real, normalised
# registers, checked against it to 1e-12 in tests/test_learning_learners.py.


def grover_once_uniform(x: np.ndarray, good: np.ndarray) -> np.ndarray:
    """One iteration U_u U_good about the uniform state: 2 mean(y) - y with y = U_good x.

    x: (n, N) real normalised registers; good: (n,) action indices.  The map is
    orthogonal, so the result stays normalised up to rounding (renormalised here, as
    ``amplify`` does)."""
    n = np.arange(x.shape[0])
    y = x.copy()
    y[n, good] *= -1.0
    z = (2.0 / y.shape[1]) * y.sum(axis=1, keepdims=True) - y
    return z / np.sqrt((z * z).sum(axis=1, keepdims=True))


def amplify_about_self(x: np.ndarray, good: np.ndarray, iterations: np.ndarray) -> np.ndarray:
    """(U_x U_good)^L x for real normalised x: a rotation by 2 theta per iteration in the
    plane of |good> and the rest of x, sin(theta) = x_good (signed).

    So the good amplitude becomes sin((2L + 1) theta) and every other one is scaled by
    cos((2L + 1) theta) / cos(theta).  Callers keep |x_good| <= 1/2 where L > 0 (the
    promotion cap), so cos(theta) >= 0.87 and the ratio is well conditioned."""
    n = np.arange(x.shape[0])
    c = np.clip(x[n, good], -1.0, 1.0)
    theta = np.arcsin(c)
    turned = (2.0 * iterations + 1.0) * theta
    out = x * (np.cos(turned) / np.cos(theta))[:, None]
    out[n, good] = np.sin(turned)
    return out / np.sqrt((out * out).sum(axis=1, keepdims=True))


class QRLGrover(ValueLearner):
    """The 2008 QRL: L = int(k (r + V(s'))) Grover iterations on the chosen action."""

    name = "qrl-grover"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        seeds: Sequence[int],
        alpha: float | Sequence[float],
        gamma: float = DEFAULT_HYPER["qrl-grover"]["gamma"],
        k: float | Sequence[float] = DEFAULT_HYPER["qrl-grover"]["k"],
    ) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma)
        self.k = per_row(k, self.n_seeds, "k")  # one per row: a k sweep is one batch
        if not np.all(np.isfinite(self.k) & (self.k > 0)):
            raise ValueError(f"k must be > 0, got {k!r}")
        self.cap = grover_iterations_cap(self.n_actions)
        self.amp = np.full((self.n_seeds, self.n_states, self.n_actions), 1.0 / np.sqrt(self.n_actions))
        self.iterations_applied = 0  # total Grover iterations run: the oracle cost

    def act(self, idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        u = self.rng.uniform(idx, 1)[:, 0]
        return _sample(_rows(self.amp, idx, s) ** 2, u)

    def update(self, idx, s, a, r, s2, done) -> None:
        target = self._td_update(idx, s, r, s2, done)
        L = np.clip(np.floor(self.k[idx] * target), 0, self.cap).astype(np.int64)
        go = L > 0
        if go.any():
            rows, states, acts = idx[go], s[go], a[go]
            if self.cap == 1:  # four actions: L is 0 or 1, one iteration in closed form
                _set_rows(self.amp, rows, states, grover_once_uniform(_rows(self.amp, rows, states), acts))
            else:
                _set_rows(self.amp, rows, states, amplify(_rows(self.amp, rows, states), acts, L[go]))
            self.iterations_applied += int(L.sum())

    def table(self) -> np.ndarray:
        return self.amp**2

    def _scores(self, rows: np.ndarray | slice) -> np.ndarray:
        return np.abs(self.amp[rows])

    def amplitudes(self) -> np.ndarray:
        return self.amp.copy()


class QRLGroverAA(QRLGrover):
    """Amplitude amplification from the register's current state, with demotion.

    Why a variant: ``qrl-grover`` reflects about the uniform state with a cap fixed for
    a uniform register, so a second iteration on an already-certain action rotates it
    back to uniform, and its L is never negative, so a certain bad action is never
    demoted (docs/learning.md).  Here:

    * Signal: the TD error delta = r + gamma V(s') - V(s) (V before its update), the
      advantage of the chosen action over the state's value.  The paper's r + V(s') is
      positive for every move, backwards ones included, whenever V > 0; a demotion
      rule needs a signal whose sign says "worse than usual".
    * Promotion (delta > 0): L = int(k delta) iterations (U_psi U_a)^L reflecting about
      the register's current state psi (``amplify(..., about=psi)``), so the chosen
      amplitude goes from sin(phi) to sin((2L + 1) phi), sin(phi) = |C_a|.  L is capped
      at int(pi/(4 phi) - 1/2): the last count that does not rotate past |a>; a certain
      action (phi = pi/2) gets L = 0, so nothing over-rotates.
    * Demotion (delta < 0): amplification about psi cannot lower |C_a| (the complement's
      oracle is minus the action's, the same rotation up to a global phase; the inverse
      iteration about psi only flips C_a's sign), and from a certain register there is
      nothing left to amplify.  So a demotion rotates away from |a> about the
      register's initial, uniform state: the inverse iteration
      (U_u U_a)^-L = U_a (U_u U_a)^L U_a, i.e. amplify() between two sign flips of C_a.
      L = int(k |delta|) capped at grover_iterations_cap(N) (one for four actions), and
      applied only where it lowers |C_a| (rotating past zero would raise it again).
      A certain action demoted once is back to probability 1/N.
    """

    name = "qrl-grover-aa"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        seeds: Sequence[int],
        alpha: float | Sequence[float],
        gamma: float = DEFAULT_HYPER["qrl-grover-aa"]["gamma"],
        k: float | Sequence[float] = DEFAULT_HYPER["qrl-grover-aa"]["k"],
    ) -> None:
        super().__init__(n_states, n_actions, seeds, alpha, gamma, k)
        self.demote_cap = self.cap  # iterations_applied counts promotions + demotions

    @staticmethod
    def promotion_cap(c: np.ndarray) -> np.ndarray:
        """int(pi/(4 phi) - 1/2), sin(phi) = |c|: 0 for a certain action, large for a tiny one."""
        phi = np.arcsin(np.clip(np.abs(c), 0.0, 1.0))
        with np.errstate(divide="ignore"):
            cap = np.floor(np.pi / (4.0 * phi) - 0.5 + 1e-9)
        return np.where(phi > 1e-12, np.clip(cap, 0, 1 << 20), 0).astype(np.int64)

    def update(self, idx, s, a, r, s2, done) -> None:
        delta, _ = self._td(idx, s, r, s2)
        kd = self.k[idx] * delta
        moving = np.nonzero(np.abs(kd) >= 1.0)[0]  # L = int(k |delta|) >= 1: most steps have none
        if moving.size == 0:
            return
        rows, states, acts, kd = idx[moving], s[moving], a[moving], kd[moving]
        n = np.arange(moving.size)
        row = _rows(self.amp, rows, states)  # (n, A) copy
        c = row[n, acts]
        up = np.zeros(moving.size, dtype=np.int64)
        pos = kd > 0
        up[pos] = np.minimum(np.floor(kd[pos]), self.promotion_cap(c[pos])).astype(np.int64)
        down = np.minimum(np.floor(np.maximum(-kd, 0.0)), self.demote_cap).astype(np.int64)
        go = up > 0
        if go.any():
            row[go] = amplify_about_self(row[go], acts[go], up[go])
        dn = down > 0
        if dn.any():
            flip = row[dn].copy()
            m = np.arange(flip.shape[0])
            flip[m, acts[dn]] *= -1.0
            if self.demote_cap == 1:
                new = grover_once_uniform(flip, acts[dn])
            else:
                new = amplify(flip, acts[dn], down[dn])
            new[m, acts[dn]] *= -1.0
            lower = np.abs(new[m, acts[dn]]) < np.abs(row[dn][m, acts[dn]]) - 1e-12
            sel = np.nonzero(dn)[0]
            row[sel[lower]] = new[lower]
            down[sel[~lower]] = 0
        if go.any() or dn.any():
            _set_rows(self.amp, rows, states, row)
            self.iterations_applied += int(up.sum() + down.sum())
