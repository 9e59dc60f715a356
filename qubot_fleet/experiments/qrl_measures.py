"""What the QRL study measures: per seed (``SeedOutcomes``) and per configuration
(``ConfigSummary``: algorithm, world, slip, alpha), with intervals.

Why separate from the runner: these are the definitions the plan in docs/learning.md
fixes (convergence, lock-in, behaviour at the end, censored medians), so they live in
one place that the runner, the tests of hypotheses and the report all read.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from qubot_fleet.learning.train import BatchResult, first_streak
from qubot_fleet.stats import bootstrap_ci, wilson

__all__ = ["ConfigSummary", "SeedOutcomes", "censored", "outcomes_of", "summarise_config"]

STOP_CONVERGED, STOP_EPISODES, STOP_MOVES = "converged", "episodes", "moves"


@dataclass(frozen=True)
class SeedOutcomes:
    """One configuration's seeds; arrays have one entry per seed.

    converged: episode e (1-based) at which the W-episode optimal streak began, 0 if
    none; moves_to_converge: environment steps in episodes 1..e (0 if not converged);
    lockin: ended not converged on a stable longer route; final_length: greedy route
    moves at the end (-1: does not reach the goal); behaviour: mean moves per episode
    over the last ``tail`` episodes run; stop: why the seed stopped; first_streak:
    episode at which the first W-episode optimal run began (0 if none), what early stop
    would report: equal to ``converged`` for every seed unless early stop changes the
    result (compared on the pilot's full-horizon runs).
    """

    algorithm: str
    world: str
    slip: float
    alpha: float
    hyper: dict[str, float]
    optimum: int
    seeds: tuple[int, ...]
    converged: np.ndarray
    moves_to_converge: np.ndarray
    episodes_run: np.ndarray
    moves_run: np.ndarray
    lockin: np.ndarray
    final_length: np.ndarray
    behaviour: np.ndarray
    stop: tuple[str, ...]
    first_streak: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.seeds)

    @property
    def key(self) -> tuple[str, str, float, float]:
        return (self.algorithm, self.world, self.slip, self.alpha)


def outcomes_of(result: BatchResult, world: str, window: int, tail: int, max_moves: int | None) -> SeedOutcomes:
    """The per-seed measures of one (algorithm, slip, alpha) batch run with a window."""
    ran = result.episodes_run()
    conv = result.converged()
    cum = np.cumsum(result.steps, axis=1)
    n = len(result.seeds)
    converged = np.array([0 if c is None else c for c in conv], dtype=np.int64)
    moves_to = np.array([0 if c is None else int(cum[i, c - 1]) for i, c in enumerate(conv)], dtype=np.int64)
    moves_run = result.steps.sum(axis=1)
    final = np.array([result.greedy[i, int(ran[i]) - 1] if ran[i] else -1 for i in range(n)], dtype=np.int64)
    lockin = np.zeros(n, dtype=np.bool_)
    behaviour = np.zeros(n)
    stop = []
    for i in range(n):
        k = int(ran[i])
        last = result.greedy[i, max(0, k - window) : k]
        lockin[i] = converged[i] == 0 and k >= window and final[i] > result.optimum and bool(np.all(last == final[i]))
        behaviour[i] = float(result.steps[i, max(0, k - tail) : k].mean()) if k else float("nan")
        if converged[i] and k == converged[i] + window - 1:  # ended with its window: early stop
            stop.append(STOP_CONVERGED)
        elif max_moves is not None and moves_run[i] >= max_moves:
            stop.append(STOP_MOVES)
        else:
            stop.append(STOP_EPISODES)
    return SeedOutcomes(
        algorithm=result.algorithm,
        world=world,
        slip=float(result.slip),
        alpha=float(result.alpha),
        hyper=dict(result.hyper),
        optimum=int(result.optimum),
        seeds=tuple(result.seeds),
        converged=converged,
        moves_to_converge=moves_to,
        episodes_run=np.asarray(ran, dtype=np.int64),
        moves_run=moves_run,
        lockin=lockin,
        final_length=final,
        behaviour=behaviour,
        stop=tuple(stop),
        first_streak=np.array(
            [first_streak(result.greedy[i, : int(ran[i])], result.optimum, window) or 0 for i in range(n)],
            dtype=np.int64,
        ),
    )


def censored(values: np.ndarray, converged: np.ndarray) -> np.ndarray:
    """Values with the non-converged seeds set to +inf (later than every converged one)."""
    return np.where(converged > 0, values.astype(float), np.inf)


def _finite_or_none(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def _median_block(values: np.ndarray, converged: np.ndarray, resamples: int, seed: int) -> dict:
    """Censored median over all seeds and median over converged seeds, each with its CI."""
    all_seeds = censored(values, converged)
    lo, hi = bootstrap_ci(all_seeds, resamples=resamples, seed=seed)
    ok = values[converged > 0].astype(float)
    block: dict[str, Any] = {
        "median": _finite_or_none(float(np.median(all_seeds))),
        "ci": [_finite_or_none(lo), _finite_or_none(hi)],
        "median_converged": None,
        "ci_converged": [None, None],
    }
    if ok.size:
        clo, chi = bootstrap_ci(ok, resamples=resamples, seed=seed)
        block.update(median_converged=float(np.median(ok)), ci_converged=[clo, chi])
    return block


@dataclass(frozen=True)
class ConfigSummary:
    """Every measure of one configuration, with its interval (the summary JSON's objects).

    Medians that are None were not reached (at least half the seeds did not converge);
    an interval end that is None lies beyond the horizon.
    """

    algorithm: str
    world: str
    slip: float
    alpha: float
    hyper: dict[str, float]
    optimum: int
    seeds: int
    converged: int
    converged_ci: list[float]
    episodes_to_converge: dict
    moves_to_converge: dict
    lockins: int
    lockin_ci: list[float]
    behaviour_end: float
    behaviour_end_ci: list[float]
    stopped_on_episodes: int
    stopped_on_moves: int

    def to_json(self) -> dict:
        return asdict(self)

    @property
    def median_moves(self) -> float:
        """For ordering: the censored median moves, inf when not reached."""
        m = self.moves_to_converge["median"]
        return float("inf") if m is None else float(m)

    @property
    def median_moves_converged(self) -> float:
        m = self.moves_to_converge["median_converged"]
        return float("inf") if m is None else float(m)


def summarise_config(out: SeedOutcomes, resamples: int, seed: int = 0) -> ConfigSummary:
    n = out.n
    k = int((out.converged > 0).sum())
    locks = int(out.lockin.sum())
    behaviour = out.behaviour[np.isfinite(out.behaviour)]
    blo, bhi = bootstrap_ci(behaviour, statistic=np.mean, resamples=resamples, seed=seed) if behaviour.size else (0, 0)
    return ConfigSummary(
        algorithm=out.algorithm,
        world=out.world,
        slip=out.slip,
        alpha=out.alpha,
        hyper=out.hyper,
        optimum=out.optimum,
        seeds=n,
        converged=k,
        converged_ci=list(wilson(k, n)),
        episodes_to_converge=_median_block(out.converged, out.converged, resamples, seed),
        moves_to_converge=_median_block(out.moves_to_converge, out.converged, resamples, seed),
        lockins=locks,
        lockin_ci=list(wilson(locks, n)),
        behaviour_end=float(behaviour.mean()) if behaviour.size else float("nan"),
        behaviour_end_ci=[float(blo), float(bhi)],
        stopped_on_episodes=sum(s == STOP_EPISODES for s in out.stop),
        stopped_on_moves=sum(s == STOP_MOVES for s in out.stop),
    )
