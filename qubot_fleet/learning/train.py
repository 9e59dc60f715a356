"""Run learning tasks: episodes on a world for a batch of seeds, curves and greedy checks.

Why the greedy check after every episode: "converged" in the issue means the greedy
policy reaches the optimum and keeps it, which the behaviour curve alone cannot show
(QRL's behaviour policy stays stochastic while its amplitudes are not yet certain).

An episode starts at ``start`` and ends on entering ``goal`` or after ``max_steps``
moves (then it counts max_steps).  Steps per episode (moves, blocked ones included)
is the paper's Fig. 4 quantity; its optimum on the shipped map is 24 moves (the paper's
"25 steps" counts the 25 cells of that route, see the map's header).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from qubot_fleet.learning.base import SeedStreams
from qubot_fleet.learning.greedy import converged_episode, first_streak, greedy_lengths, greedy_path
from qubot_fleet.learning.learners import Learner, make_learner
from qubot_fleet.progress import Progress
from qubot_fleet.world.dynamics import check_slip, executed_actions
from qubot_fleet.world.grid import Cell, World
from qubot_fleet.world.rewards import DEFAULT_REWARDS, Rewards

__all__ = [
    "DEFAULT_MAX_STEPS",
    "ENV_SALT",
    "BatchResult",
    "Episodes",
    "TrainResult",
    "converged_episode",
    "first_streak",
    "greedy_lengths",
    "greedy_path",
    "run_episodes",
    "train",
    "train_batch",
    "train_sweep",
]

DEFAULT_MAX_STEPS = 1000
ENV_SALT = 1  # the environment's stream of a seed (slip draws): SeedStreams(seeds, salt=ENV_SALT)


@dataclass
class TrainResult:
    """One seed's learning task, as the robot reports it.

    curve: moves per episode.  greedy_path_length: moves of the final greedy policy
    from start to goal, None if it does not reach the goal.  values: (rows, cols) V(s)
    (max_a Q for the baselines).  table: (rows, cols, A) |C_a|^2 for QRL, Q for the
    baselines; amplitudes: (rows, cols, A) C_a for the QRL rules, else None.
    converged_episode: episodes after which the greedy policy reached the optimum and
    kept it to the end (1-based), None if it never settled.
    """

    algorithm: str
    alpha: float
    seed: int
    curve: list[int]
    greedy_path_length: int | None
    optimum: int
    values: np.ndarray
    table: np.ndarray
    amplitudes: np.ndarray | None
    converged_episode: int | None
    greedy_curve: list[int | None] = field(default_factory=list)

    def greedy_actions(self) -> np.ndarray:
        """(rows, cols) greedy action index per cell (first action on ties)."""
        return np.argmax(self.table, axis=2)


@dataclass
class BatchResult:
    """A batch of seeds: steps (B, E), greedy (B, E) with -1 where greedy fails."""

    algorithm: str
    alpha: float
    seeds: list[int]
    steps: np.ndarray
    greedy: np.ndarray
    optimum: int
    values: np.ndarray  # (B, rows, cols)
    table: np.ndarray  # (B, rows, cols, A)
    amplitudes: np.ndarray | None
    hyper: dict[str, float]
    slip: float = 0.0
    ran: np.ndarray | None = None  # (B,) episodes each row ran (early stop); None: all
    window: int | None = None  # converged needs this many optimal episodes in a row

    @property
    def episodes(self) -> int:
        return int(self.steps.shape[1])

    def episodes_run(self) -> np.ndarray:
        return np.full(len(self.seeds), self.episodes) if self.ran is None else self.ran

    def converged(self) -> list[int | None]:
        ran = self.episodes_run()
        return [converged_episode(g[: int(k)], self.optimum, self.window) for g, k in zip(self.greedy, ran)]

    def seed_result(self, i: int) -> TrainResult:
        k = int(self.episodes_run()[i])
        g = self.greedy[i, :k]
        return TrainResult(
            algorithm=self.algorithm,
            alpha=self.alpha,
            seed=self.seeds[i],
            curve=[int(x) for x in self.steps[i, :k]],
            greedy_path_length=None if g[-1] < 0 else int(g[-1]),
            optimum=self.optimum,
            values=self.values[i],
            table=self.table[i],
            amplitudes=None if self.amplitudes is None else self.amplitudes[i],
            converged_episode=self.converged()[i],
            greedy_curve=[None if x < 0 else int(x) for x in g],
        )


@dataclass
class Episodes:
    """What ``run_episodes`` returns: steps and greedy lengths (B, E), episodes run (B,).

    Entries past a row's ``ran`` are 0 (steps) and -1 (greedy): the row had stopped.
    """

    steps: np.ndarray
    greedy: np.ndarray
    ran: np.ndarray


def run_episodes(
    world: World,
    learner: Learner,
    episodes: int,
    start: int,
    goal: int,
    rewards: Rewards = DEFAULT_REWARDS,
    max_steps: int = DEFAULT_MAX_STEPS,
    progress: Progress | None = None,
    slip: np.ndarray | None = None,
    env: SeedStreams | None = None,
    window: int | None = None,
    max_moves: int | None = None,
    optimum: int | None = None,
    active: np.ndarray | None = None,
) -> Episodes:
    """Every row runs its own episodes back to back, up to ``episodes`` each.

    Why rows do not wait for each other: a row that finishes an episode starts its next
    one at once, so the loop runs max over rows of total moves, not the sum over
    episodes of the slowest row.  Each row draws only from its own streams (the
    learner's, and ``env`` for slip), so the result is the same as running it alone.

    slip: (B,) slip probabilities, drawn from ``env`` (one environment stream per row);
    None for a deterministic world.  A row also stops early at the end of an episode
    once its greedy route has had length ``optimum`` for ``window`` episodes in a row,
    or once its moves over all episodes reach ``max_moves``.  progress(done, total)
    counts the episodes a stopped row no longer needs as done.  active: (B,) bools, the
    rows to run (the others run no episode: ran 0); None runs every row.
    """
    n = learner.n_seeds
    if slip is not None and env is None:
        raise ValueError("slip needs env, the rows' environment streams")
    if window is not None and optimum is None:
        raise ValueError("an early-stop window needs the optimum")
    trans = world.transitions
    n_actions = trans.shape[1]
    done_of = trans == goal
    reward_of = np.where(done_of, rewards.goal, np.where(world.moved, rewards.step, rewards.blocked))
    # One flat index per step reads all three tables (a 1-D take costs a third of a 2-D gather).
    trans_f, done_f, reward_f = trans.ravel(), done_of.ravel(), reward_of.ravel()
    # A row's greedy length depends only on its greedy policy, which most episodes leave
    # unchanged once a route is learnt: remember both and recompute only on a change.
    known_policy = np.full((n, world.n_states), -1, dtype=np.int64)
    known_length = np.full(n, -1, dtype=np.int64)
    steps = np.zeros((n, episodes), dtype=np.int64)
    greedy = np.full((n, episodes), -1, dtype=np.int64)
    ep = np.zeros(n, dtype=np.int64)
    total = np.zeros(n, dtype=np.int64)
    streak = np.zeros(n, dtype=np.int64)
    alive = np.ones(n, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_).copy()
    idx = np.nonzero(alive)[0]
    learner.begin_episode(idx)
    finished = (n - idx.size) * episodes
    # The running rows' position and moves are kept compact, aligned with idx, so a
    # step reads and writes them without gathering from the full batch.
    pos_i = np.full(idx.size, start, dtype=np.int64)
    moves_i = np.zeros(idx.size, dtype=np.int64)
    while idx.size:
        s = pos_i
        a = learner.act(idx, s)
        x = a if slip is None or env is None else executed_actions(a, slip[idx], env.uniform(idx, 2), learner.n_actions)
        f = s * n_actions + x
        s2 = trans_f.take(f)
        done = done_f.take(f)
        learner.update(idx, s, a, reward_f.take(f), s2, done)
        moves_i += 1
        pos_i = s2
        ended = done | (moves_i >= max_steps)
        if ended.any():
            rows = idx[ended]
            policy = learner.greedy(rows)
            g = known_length[rows]
            changed = (policy != known_policy[rows]).any(axis=1)
            if changed.any():
                fresh = rows[changed]
                g[changed] = greedy_lengths(world, policy[changed], start, goal)
                known_policy[fresh] = policy[changed]
                known_length[fresh] = g[changed]
            m = moves_i[ended]
            steps[rows, ep[rows]] = m
            greedy[rows, ep[rows]] = g
            total[rows] += m
            ep[rows] += 1
            moves_i[ended] = 0
            pos_i[ended] = start
            learner.begin_episode(rows)
            stop = ep[rows] >= episodes
            if window is not None:
                streak[rows] = np.where(g == optimum, streak[rows] + 1, 0)
                stop |= streak[rows] >= window
            if max_moves is not None:
                stop |= total[rows] >= max_moves
            if stop.any():
                alive[rows[stop]] = False
                keep = alive[idx]
                idx, pos_i, moves_i = idx[keep], pos_i[keep], moves_i[keep]
            finished += rows.size + int((episodes - ep[rows[stop]]).sum())
            if progress is not None:
                progress(finished, n * episodes)
    return Episodes(steps=steps, greedy=greedy, ran=ep)


def train_sweep(
    world: World,
    algorithm: str,
    episodes: int,
    alphas: Sequence[float],
    seeds: Sequence[int],
    start: Cell | None = None,
    goal: Cell | None = None,
    rewards: Rewards = DEFAULT_REWARDS,
    max_steps: int = DEFAULT_MAX_STEPS,
    exploration: str | None = None,
    progress: Progress | None = None,
    slip: float | Sequence[float] = 0.0,
    window: int | None = None,
    max_moves: int | None = None,
    stop_early: bool = True,
    **hyper: float | Sequence[float],
) -> list[BatchResult]:
    """Every (slip, alpha, seed) triple as one numpy batch; one BatchResult per (slip, alpha).

    slip: one probability or several (results slip-major, then alpha).  One
    hyperparameter may be a sequence (e.g. ``lam=[0.3, 1, 3]``): then its values are
    swept too, value-major, and each result's ``hyper`` says its value.  window and
    max_moves: the early-stop rules of ``run_episodes``; with a window, ``converged``
    asks for that many optimal episodes in a row (stop_early=False keeps that meaning
    but runs every seed to the horizon: the check that early stop changes nothing).  progress(episodes finished over all
    rows, total) is called as rows finish episodes.
    """
    if int(episodes) != episodes or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if window is not None and (int(window) != window or window < 1):
        raise ValueError(f"window must be a positive integer, got {window!r}")
    if max_moves is not None and (int(max_moves) != max_moves or max_moves < 1):
        raise ValueError(f"max_moves must be a positive integer, got {max_moves!r}")
    alphas = [float(a) for a in alphas]
    slips = [check_slip(p) for p in (np.atleast_1d(np.asarray(slip, dtype=float)).tolist())]
    seeds = [int(x) for x in seeds]
    if not alphas or not seeds or not slips:
        raise ValueError("need at least one alpha, one slip and one seed")
    swept = {k: [float(x) for x in cast(Sequence[float], v)] for k, v in hyper.items() if np.ndim(v)}
    if len(swept) > 1 or any(not v for v in swept.values()):
        raise ValueError(f"at most one hyperparameter may be swept, with at least one value; got {sorted(swept)}")
    start = world.start if start is None else start
    goal = world.goal if goal is None else goal
    for label, cell in (("start", start), ("goal", goal)):
        if not world.is_free((int(cell[0]), int(cell[1]))):
            raise ValueError(f"{label} {tuple(cell)} is blocked or off the {world.rows}x{world.cols} grid")
    s0, g0 = world.index(start), world.index(goal)
    if s0 == g0:
        raise ValueError(f"start and goal are the same cell {tuple(start)}: nothing to learn")
    optimum = world.optimal_moves(start, goal)  # raises if goal is unreachable
    name, values = next(iter(swept.items())) if swept else (None, [None])
    cells = [(v, p, a) for v in values for p in slips for a in alphas]  # value-, then slip-, then alpha-major
    n = len(seeds)
    row_seeds = seeds * len(cells)
    fixed: dict[str, Any] = {k: v for k, v in hyper.items() if k not in swept}
    if name is not None:
        fixed[name] = np.repeat([c[0] for c in cells], n)
    row_alpha = np.repeat([c[2] for c in cells], n)
    learner = make_learner(
        algorithm, world.n_states, 4, row_seeds, cast(Sequence[float], row_alpha), exploration, **fixed
    )
    row_slip = np.repeat([c[1] for c in cells], n)
    slipping = bool(np.any(row_slip > 0))
    run = run_episodes(
        world,
        learner,
        int(episodes),
        s0,
        g0,
        rewards,
        int(max_steps),
        progress,
        slip=row_slip if slipping else None,
        env=SeedStreams(row_seeds, salt=ENV_SALT) if slipping else None,
        window=None if window is None or not stop_early else int(window),
        max_moves=None if max_moves is None else int(max_moves),
        optimum=optimum,
    )
    shape = (learner.n_seeds, world.rows, world.cols)
    values_t = learner.values().reshape(shape)
    table = learner.table().reshape(shape + (4,))
    amps = learner.amplitudes().reshape(shape + (4,)) if hasattr(learner, "amplitudes") else None
    names = [k for k in ("gamma", "lam", "k", "epsilon", "tau") if hasattr(learner, k)]
    out = []
    for j, (_v, p, alpha) in enumerate(cells):
        sl = slice(j * n, (j + 1) * n)
        out.append(
            BatchResult(
                algorithm=learner.name,
                alpha=alpha,
                seeds=list(seeds),
                steps=run.steps[sl],
                greedy=run.greedy[sl],
                optimum=optimum,
                values=values_t[sl],
                table=table[sl],
                amplitudes=None if amps is None else amps[sl],
                hyper={k: _row_value(getattr(learner, k), j * n) for k in names},
                slip=p,
                ran=run.ran[sl],
                window=None if window is None else int(window),
            )
        )
    return out


def _row_value(value: float | np.ndarray, row: int) -> float:
    """A hyperparameter's value for one row (it is a number or one per row)."""
    flat = np.asarray(value, dtype=float).reshape(-1)
    return float(flat[row] if flat.size > 1 else flat[0])


def train_batch(
    world: World,
    algorithm: str,
    episodes: int,
    alpha: float,
    seeds: Sequence[int],
    start: Cell | None = None,
    goal: Cell | None = None,
    **kwargs,
) -> BatchResult:
    """One alpha, many seeds in one numpy pass (see train_sweep for kwargs)."""
    return train_sweep(world, algorithm, episodes, [alpha], seeds, start, goal, **kwargs)[0]


def train(
    world: World,
    algorithm: str,
    episodes: int,
    alpha: float,
    seed: int = 0,
    start: Cell | None = None,
    goal: Cell | None = None,
    **kwargs,
) -> TrainResult:
    """One learning task for one seed (what a qubot runs for a ``learn`` task).

    Same run as seed ``seed`` inside any ``train_batch`` with the same settings.
    kwargs: rewards, max_steps, exploration, progress, and hyperparameters.
    """
    return train_batch(world, algorithm, episodes, alpha, [seed], start, goal, **kwargs).seed_result(0)
