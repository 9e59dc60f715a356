"""Episodes per second of every learner, trained on a batch of seeds in one numpy pass.

The yardstick is the environment alone: the same world's transition table stepped for
the same batch of seeds with uniformly random actions, in the same kind of numpy loop
that `learning.train` runs (gather, where, index), without a learner. Its steps per
second is the ceiling any learner here could reach; the ratio says what the learner
itself costs per step, and means the same on any machine.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from qubot_fleet.learning.train import train_batch
from qubot_fleet.progress import Progress
from qubot_fleet.world.grid import World


@dataclass
class LearnerRate:
    algorithm: str
    seeds: int
    episodes: int
    seconds: float
    steps: int
    final_mean_steps: float  # mean moves in the last episode, across seeds
    converged: int  # seeds whose greedy policy ended on the optimum

    @property
    def episodes_per_s(self) -> float:
        return self.seeds * self.episodes / self.seconds if self.seconds > 0 else float("nan")

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else float("nan")


def random_walk_steps_per_s(world: World, n_seeds: int, steps: int, seed: int = 0) -> float:
    """Steps per second of `n_seeds` random walkers on `world`, reset at the goal."""
    rng = np.random.default_rng(seed)
    start, goal = world.index(world.start), world.index(world.goal)
    pos = np.full(n_seeds, start, dtype=np.int64)
    idx = np.arange(n_seeds)
    t0 = time.perf_counter()
    for _ in range(steps):
        a = rng.integers(0, 4, size=idx.size)
        s2 = world.transitions[pos[idx], a]
        moved = world.moved[pos[idx], a]
        done = s2 == goal
        _r = np.where(done, 1.0, np.where(moved, 0.0, -1.0))
        pos[idx] = np.where(done, start, s2)
    dt = time.perf_counter() - t0
    return n_seeds * steps / dt


def learner_rate(
    world: World,
    algorithm: str,
    seeds: Sequence[int],
    episodes: int,
    alpha: float,
    max_steps: int,
    progress: Progress | None = None,
) -> LearnerRate:
    """One learner on all seeds at once; progress(episodes finished, total) as seeds finish."""
    t0 = time.perf_counter()
    result = train_batch(world, algorithm, episodes, alpha, list(seeds), max_steps=max_steps, progress=progress)
    dt = time.perf_counter() - t0
    return LearnerRate(
        algorithm=algorithm,
        seeds=len(seeds),
        episodes=episodes,
        seconds=dt,
        steps=int(result.steps.sum()),
        final_mean_steps=float(result.steps[:, -1].mean()),
        converged=sum(1 for c in result.converged() if c is not None),
    )


HEADERS = (
    "learner",
    "seeds",
    "episodes",
    "seconds",
    "episodes/s",
    "steps/s",
    "walk steps/s",
    "x walk",
    "last ep steps",
    "converged",
)


def row(r: LearnerRate, walk: float) -> list[object]:
    """One learner under HEADERS, against the random walk measured right before it."""
    return [
        r.algorithm,
        r.seeds,
        r.episodes,
        r.seconds,
        r.episodes_per_s,
        r.steps_per_s,
        walk,
        r.steps_per_s / walk,
        r.final_mean_steps,
        f"{r.converged}/{r.seeds}",
    ]
