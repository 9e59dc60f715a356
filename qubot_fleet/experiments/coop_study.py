"""Cooperative learning (the paper's Fig. 2) on the study's footing: fleets of N qubots
that share what they learn, simulated in one process, 20 seeds per fleet size.

How it relates to ``experiment cooperative``: that experiment runs every qubot as its
own process and sends the tables over the mesh (nodes/coop_worker.py); this module
runs the same merge rule on a numpy batch (every qubot of every fleet is a row), so
many seeds and fleet sizes fit in minutes.  Both apply ``learning.cooperation``'s rule:
every ``sync_every`` episodes each fleet averages its value tables (V, Q) and its
amplitudes as probabilities |C_a|^2 (renormalised), and every qubot continues from the
merge.  A fleet of one never merges.

Converged: the shared greedy route (checked at every merge, on the deterministic map)
is optimal at every merge for ``window`` episodes per qubot; episodes per qubot to
converge = episodes each qubot had run at the first merge of that streak; moves per
qubot = the mean over the fleet of each qubot's moves until then; fleet moves = their
sum.  A fleet stops on converging, on the episode horizon, or when its mean moves per
qubot reach the move budget.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from qubot_fleet.learning.base import SeedStreams
from qubot_fleet.learning.cooperation import TABLES, merge_stack
from qubot_fleet.learning.learners import Learner, make_learner
from qubot_fleet.learning.train import ENV_SALT, greedy_lengths, run_episodes
from qubot_fleet.progress import Progress
from qubot_fleet.world.catalog import resolve_world
from qubot_fleet.world.rewards import Rewards

__all__ = ["MEMBER_STRIDE", "CoopJob", "CoopOutcomes", "run_coop_job"]

MEMBER_STRIDE = 100_000  # qubot j of a fleet learns with seed (seed + j * MEMBER_STRIDE)


@dataclass(frozen=True)
class CoopJob:
    algorithm: str
    world: str
    alpha: float
    hyper: tuple[tuple[str, float], ...]
    fleets: tuple[int, ...]
    seeds: tuple[int, ...]
    episodes: int
    max_steps: int
    max_moves: int | None
    window: int
    sync_every: int
    rewards: Rewards
    slip: float = 0.0

    @property
    def units(self) -> int:
        return len(self.fleets) * len(self.seeds) * self.episodes

    @property
    def label(self) -> str:
        return f"cooperative {self.algorithm} fleets {','.join(map(str, self.fleets))}"


@dataclass(frozen=True)
class CoopOutcomes:
    """One fleet size's seeds: converged = episodes per qubot (0: not converged)."""

    algorithm: str
    world: str
    alpha: float
    hyper: dict[str, float]
    fleet: int
    seeds: tuple[int, ...]
    converged: np.ndarray
    moves_per_qubot: np.ndarray
    fleet_moves: np.ndarray
    episodes_run: np.ndarray


def _merge_fleets(learner: Learner, blocks: list[tuple[int, int, int]], live: np.ndarray) -> None:
    """Merge every live fleet's tables in place; blocks: (first row, fleets, size)."""
    for name in TABLES:
        table = getattr(learner, name, None)
        if not isinstance(table, np.ndarray):
            continue
        for lo, n_fleets, size in blocks:
            if size == 1:
                continue
            hi = lo + n_fleets * size
            block = table[lo:hi].reshape(n_fleets, size, *table.shape[1:])
            merged = merge_stack(name, block, axis=1)
            keep = ~live[lo:hi:size]  # fleets that stopped keep their tables as they were
            merged[keep] = block[keep, 0]
            table[lo:hi] = np.repeat(merged[:, None], size, axis=1).reshape(hi - lo, *table.shape[1:])


def run_coop_job(job: CoopJob, progress: Progress | None = None) -> list[CoopOutcomes]:
    world = resolve_world(job.world)
    s0, g0 = world.index(world.start), world.index(world.goal)
    optimum = world.optimal_moves()
    rows_seed: list[int] = []
    blocks: list[tuple[int, int, int]] = []
    lo = 0
    for size in job.fleets:
        blocks.append((lo, len(job.seeds), size))
        for s in job.seeds:
            rows_seed += [s + j * MEMBER_STRIDE for j in range(size)]
        lo += len(job.seeds) * size
    n_rows = len(rows_seed)
    hyper: dict[str, Any] = dict(job.hyper)
    learner = make_learner(job.algorithm, world.n_states, 4, rows_seed, job.alpha, **hyper)
    slip = np.full(n_rows, job.slip) if job.slip > 0 else None
    env = SeedStreams(rows_seed, salt=ENV_SALT) if slip is not None else None
    # per fleet (one per block x seed): index of its first row, its size
    first = np.array([b_lo + i * size for b_lo, n, size in blocks for i in range(n)])
    size_of = np.array([size for _, n, size in blocks for _ in range(n)])
    fleet_id = np.repeat(np.arange(first.size), size_of)
    n_fleets = first.size
    live = np.ones(n_rows, dtype=np.bool_)
    moves = np.zeros(n_rows, dtype=np.int64)
    streak = np.zeros(n_fleets, dtype=np.int64)
    start_ep = np.zeros(n_fleets, dtype=np.int64)
    start_moves = np.zeros(n_fleets)
    start_fleet_moves = np.zeros(n_fleets)
    conv_ep = np.zeros(n_fleets, dtype=np.int64)
    conv_moves = np.zeros(n_fleets)
    conv_fleet = np.zeros(n_fleets)
    ran = np.zeros(n_fleets, dtype=np.int64)
    episodes = 0
    while episodes < job.episodes and live.any():
        k = min(job.sync_every, job.episodes - episodes)
        run = run_episodes(world, learner, k, s0, g0, job.rewards, job.max_steps, slip=slip, env=env, active=live)
        moves += run.steps.sum(axis=1)
        episodes += k
        fleet_live = live[first]
        ran[fleet_live] = episodes
        _merge_fleets(learner, blocks, live)
        length = greedy_lengths(world, learner.greedy(first), s0, g0)
        per_qubot = np.bincount(fleet_id, weights=moves, minlength=n_fleets) / size_of
        ok = (length == optimum) & fleet_live
        fresh = ok & (streak == 0)
        start_ep[fresh] = episodes
        start_moves[fresh] = per_qubot[fresh]
        start_fleet_moves[fresh] = per_qubot[fresh] * size_of[fresh]
        streak = np.where(ok, streak + k, 0)
        done = fleet_live & (streak >= job.window)
        conv_ep[done] = start_ep[done]
        conv_moves[done] = start_moves[done]
        conv_fleet[done] = start_fleet_moves[done]
        over = fleet_live & ~done & (job.max_moves is not None) & (per_qubot >= (job.max_moves or 0))
        stop = done | over
        live[np.isin(fleet_id, np.nonzero(stop)[0])] = False
        if progress is not None:
            progress(int(np.where(live[first], ran, job.episodes).sum()), job.units)
    out = []
    for b, (_, _n, size) in enumerate(blocks):
        sel = slice(b * len(job.seeds), (b + 1) * len(job.seeds))
        out.append(
            CoopOutcomes(
                algorithm=learner.name,
                world=job.world,
                alpha=job.alpha,
                hyper=dict(job.hyper),
                fleet=size,
                seeds=tuple(job.seeds),
                converged=conv_ep[sel].copy(),
                moves_per_qubot=conv_moves[sel].copy(),
                fleet_moves=conv_fleet[sel].copy(),
                episodes_run=ran[sel].copy(),
            )
        )
    return out
