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
  (``qrl_grover.QRLGroverAA`` says why each choice).
* ``q-learning`` and ``sarsa``: the classical baselines, with epsilon-greedy or
  softmax (Boltzmann) exploration.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from qubot_fleet.learning.base import ALGORITHMS, DEFAULT_HYPER, EXPLORATIONS, Learner, SeedStreams, parse_algorithm
from qubot_fleet.learning.classical import QLearning, Sarsa
from qubot_fleet.learning.qrl import QRL
from qubot_fleet.learning.qrl_grover import QRLGrover, QRLGroverAA

__all__ = [
    "ALGORITHMS",
    "DEFAULT_HYPER",
    "EXPLORATIONS",
    "QRL",
    "Learner",
    "QLearning",
    "QRLGrover",
    "QRLGroverAA",
    "Sarsa",
    "SeedStreams",
    "make_learner",
    "parse_algorithm",
]


def make_learner(
    algorithm: str,
    n_states: int,
    n_actions: int,
    seeds: Sequence[int],
    alpha: float | Sequence[float],
    exploration: str | None = None,
    **hyper: float | Sequence[float],
) -> Learner:
    """Build a learner by name (``qrl``, ``qrl-grover``, ``q-learning[-softmax]``, ``sarsa[-softmax]``).

    ``hyper`` overrides DEFAULT_HYPER (gamma; lam for qrl; k for qrl-grover; epsilon and
    tau for the baselines); lam, k, epsilon and tau may be one value per seed (row).
    Unknown hyperparameters are an error, not ignored.
    """
    base, explore = parse_algorithm(algorithm, exploration)
    params: dict[str, Any] = dict(DEFAULT_HYPER[base])
    unknown = set(hyper) - set(params)
    if unknown:
        raise ValueError(f"{base} takes no hyperparameter(s) {sorted(unknown)}; it takes {sorted(params)}")
    params.update({k: (v if np.ndim(v) else float(cast(float, v))) for k, v in hyper.items()})
    if base == "qrl":
        return QRL(n_states, n_actions, seeds, alpha, **params)
    if base in ("qrl-grover", "qrl-grover-aa"):
        cls_g = QRLGrover if base == "qrl-grover" else QRLGroverAA
        return cls_g(n_states, n_actions, seeds, alpha, **params)
    if explore is None:  # parse_algorithm gives every classical learner an exploration
        raise RuntimeError(f"no exploration resolved for {base}")
    cls = QLearning if base == "q-learning" else Sarsa
    return cls(n_states, n_actions, seeds, alpha, exploration=explore, **params)
