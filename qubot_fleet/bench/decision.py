"""A qubot's planning decision timed on its two noiseless paths and with noise, in one run.

Durr-Hoyer on the decision QCU runs its whole query budget (about 35 rounds for 4 to 8
actions), and a navigating qubot decides once per move. Without noise a round's register
is computed once and reused (`robot.decision._round_output`); the yardstick is the same
QCU running every round's gates (`reuse_rounds=False`), on the same seeded costs, so the
ratio says what the reuse buys on any machine. With noise every gate runs every time.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from qubot_fleet.quantum.noise import NOISELESS, NoiseModel, parse_noise
from qubot_fleet.robot.controller import Actuator, QuantumController
from qubot_fleet.robot.decision import DecisionQCU

HEADERS = ("actions", "rounds per decision", "gates ms", "reused ms", "gates / reused", "noisy ms")
NOISY = "depolarizing=0.001"


@dataclass(frozen=True)
class DecisionTiming:
    actions: int
    rounds: float
    gates_s: float
    reused_s: float
    noisy_s: float


def _time(n_actions: int, costs: Sequence[np.ndarray], reuse: bool, noise: NoiseModel) -> tuple[float, float]:
    """(seconds per decision, rounds per decision) over `costs`, seeded."""
    qcu = DecisionQCU(n_actions, np.random.default_rng(1), noise=noise, reuse_rounds=reuse)
    controller = QuantumController(qcu, Actuator(qcu.n_qubits, np.random.default_rng(2)))
    rounds = 0
    start = time.perf_counter()
    for c in costs:
        rounds += qcu.decide(c, controller).rounds
    return (time.perf_counter() - start) / len(costs), rounds / len(costs)


def time_decisions(actions: Sequence[int], decisions: int, seed: int = 0) -> list[DecisionTiming]:
    out = []
    for n in actions:
        rng = np.random.default_rng(seed)
        costs = [rng.integers(1, 40, n).astype(float) for _ in range(decisions)]
        gates, rounds = _time(n, costs, False, NOISELESS)
        reused, _ = _time(n, costs, True, NOISELESS)
        noisy, _ = _time(n, costs, True, parse_noise(NOISY))
        out.append(DecisionTiming(n, rounds, gates, reused, noisy))
    return out


def rows(timings: Sequence[DecisionTiming]) -> list[list[str]]:
    return [
        [
            str(t.actions),
            f"{t.rounds:.1f}",
            f"{t.gates_s * 1e3:.2f}",
            f"{t.reused_s * 1e3:.2f}",
            f"{t.gates_s / t.reused_s:.2f}",
            f"{t.noisy_s * 1e3:.2f}",
        ]
        for t in timings
    ]
