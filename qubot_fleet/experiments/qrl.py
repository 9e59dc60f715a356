"""The paper's Fig. 4 experiment: QRL over stepsizes, the baselines beside it (what
``experiment qrl`` runs without study options; the study is ``qrl_study``).

Why here and not in the CLI: the sweep, the summary numbers and the plot are what the
results section reports, so they must be callable (and tested) without argparse.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.experiments.errors import BadValue
from qubot_fleet.learning.learners import parse_algorithm
from qubot_fleet.learning.train import BatchResult, train_sweep
from qubot_fleet.progress import Progress
from qubot_fleet.world.catalog import resolve_world
from qubot_fleet.world.grid import World
from qubot_fleet.world.rewards import DEFAULT_REWARDS, Rewards

__all__ = [
    "FIG4_ALPHAS",
    "TABLE_COLUMNS",
    "TUNED_BASELINES",
    "Fig4Report",
    "Summary",
    "fig4_main",
    "plan",
    "plot_fig4",
    "rewards_from",
    "run_experiment",
    "summarise",
    "table_note",
    "table_rows",
    "write_csv",
]

FIG4_ALPHAS: tuple[float, ...] = (0.02, 0.04, 0.06, 0.08, 0.10, 0.20)
# The baselines' best stepsize from the sweep in docs/learning.md (20 seeds x 400
# episodes, shipped map, default rewards, alphas 0.05 0.1 0.2 0.5): the fewest median
# episodes to a kept optimum among the alphas where at least 15 of 20 seeds converged
# (ties: the smaller alpha); sarsa never reached 15/20, so it gets its most reliable
# alpha (0.5: 9/20).
TUNED_BASELINES: dict[str, float] = {
    "q-learning": 0.1,
    "q-learning-softmax": 0.1,
    "sarsa": 0.5,
    "sarsa-softmax": 0.5,
}


@dataclass(frozen=True)
class Summary:
    """One table row: how a (algorithm, alpha) batch did."""

    algorithm: str
    alpha: float
    seeds: int
    converged: int
    median_episodes: float | None
    q1_episodes: float | None
    q3_episodes: float | None
    final_mean: float
    final_sd: float
    optimum: int

    @property
    def fraction(self) -> float:
        return self.converged / self.seeds


def plan(
    algorithms: Sequence[str], alphas: Sequence[float], sweep_baselines: bool = False
) -> list[tuple[str, list[float]]]:
    """(algorithm, alphas) runs: QRL rules at every alpha, baselines at their tuned alpha."""
    runs = []
    for name in algorithms:
        base, explore = parse_algorithm(name)
        label = base if explore in (None, "epsilon") else f"{base}-{explore}"
        if base.startswith("qrl") or sweep_baselines:
            runs.append((label, [float(a) for a in alphas]))
        else:
            runs.append((label, [TUNED_BASELINES[label]]))
    return runs


def run_experiment(
    world: World,
    runs: Sequence[tuple[str, Sequence[float]]],
    seeds: Sequence[int],
    episodes: int,
    progress: Progress | None = None,
    hyper: dict[str, dict[str, float]] | None = None,
    **train_kwargs,
) -> list[BatchResult]:
    """Train every run on the same seeds, all alphas of a run as one numpy batch.

    progress(episodes finished, episodes total, text="[i/n] algorithm") per run i of n;
    hyper maps an algorithm name to extra hyperparameters for it.
    """
    results: list[BatchResult] = []
    for i, (alg, alphas) in enumerate(runs):
        cb = None
        if progress is not None:

            def cb(
                done: int | None = None, total: int | None = None, *, text: str | None = None, _i=i, _alg=alg
            ) -> None:
                progress(done, total, text=f"[{_i + 1}/{len(runs)}] {_alg}, episodes over all alphas x seeds")

        extra: dict[str, Any] = dict((hyper or {}).get(alg, {}))
        kwargs: dict[str, Any] = {**train_kwargs, **extra}
        results.extend(train_sweep(world, alg, episodes, alphas, seeds, progress=cb, **kwargs))
    return results


def summarise(result: BatchResult, final_fraction: float = 0.1) -> Summary:
    """Converged seeds, episodes to a kept optimum (median, quartiles), final steps mean +- sd.

    "Final" is the last ``final_fraction`` of episodes (at least one), over all seeds.
    """
    conv = [c for c in result.converged() if c is not None]
    tail = max(1, int(round(result.episodes * final_fraction)))
    final = result.steps[:, -tail:].astype(float)
    q = np.percentile(conv, [25, 50, 75]) if conv else [None, None, None]
    return Summary(
        algorithm=result.algorithm,
        alpha=result.alpha,
        seeds=len(result.seeds),
        converged=len(conv),
        median_episodes=None if q[1] is None else float(q[1]),
        q1_episodes=None if q[0] is None else float(q[0]),
        q3_episodes=None if q[2] is None else float(q[2]),
        final_mean=float(final.mean()),
        final_sd=float(final.std()),
        optimum=result.optimum,
    )


TABLE_COLUMNS = ("algorithm", "alpha", "converged", "episodes to optimum", "final steps")


def table_rows(rows: Sequence[Summary]) -> list[list[str]]:
    """One row per (algorithm, alpha) under TABLE_COLUMNS; the terminal UI draws them."""
    out = []
    for r in rows:
        if r.median_episodes is None:
            eps = "never"
        else:
            eps = f"{r.median_episodes:.0f} [{r.q1_episodes:.0f}-{r.q3_episodes:.0f}]"
        final = f"{r.final_mean:.1f} +- {r.final_sd:.1f}"
        out.append([r.algorithm, f"{r.alpha:.2f}", f"{r.converged}/{r.seeds}", eps, final])
    return out


def table_note(optimum: int | str) -> str:
    return (
        f"episodes to optimum: median [quartiles] over converged seeds of the episode after which the greedy "
        f"policy takes the optimum ({optimum} moves) and keeps it; final steps: "
        "behaviour moves per episode over the last 10% of episodes, all seeds."
    )


@dataclass
class Fig4Report:
    """What the Fig. 4 run prints: a line about the run, the table, then notes."""

    intro: str
    rows: list[list[str]]
    notes: list[str]


def write_csv(results: Sequence[BatchResult], stream: io.TextIOBase) -> None:
    """Long format: one row per (algorithm, alpha, seed, episode)."""
    w = csv.writer(stream)
    w.writerow(["algorithm", "alpha", "seed", "episode", "steps", "greedy_length"])
    for res in results:
        for i, seed in enumerate(res.seeds):
            for e in range(res.episodes):
                g = int(res.greedy[i, e])
                w.writerow([res.algorithm, f"{res.alpha:g}", seed, e + 1, int(res.steps[i, e]), "" if g < 0 else g])


def plot_fig4(results: Sequence[BatchResult], path: str, title: str = "", dpi: int = 72) -> None:
    """Steps per episode, median and quartile band, one line per alpha (QRL panels)
    and one per baseline; a dashed line at the optimum.  Needs matplotlib (plot extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[BatchResult]] = {}
    for res in results:
        key = res.algorithm if res.algorithm.startswith("qrl") else "baselines (tuned alpha)"
        groups.setdefault(key, []).append(res)
    fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.2), sharey=True, squeeze=False)
    for ax, (key, batch) in zip(axes[0], groups.items()):
        for res in batch:
            x = np.arange(1, res.episodes + 1)
            q1, med, q3 = np.percentile(res.steps, [25, 50, 75], axis=0)
            label = f"alpha={res.alpha:g}" if key.startswith("qrl") else f"{res.algorithm} (alpha={res.alpha:g})"
            (line,) = ax.plot(x, med, lw=1.3, label=label)
            ax.fill_between(x, q1, q3, color=line.get_color(), alpha=0.18, lw=0)
        ax.axhline(batch[0].optimum, color="k", ls="--", lw=0.8, label=f"optimum ({batch[0].optimum} moves)")
        ax.set_yscale("log")
        ax.set_xlabel("episode")
        ax.set_title(f"{key} ({len(batch[0].seeds)} seeds)")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("steps per episode (median, quartile band)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi, pil_kwargs={"optimize": True})
    plt.close(fig)


def rewards_from(goal: float | None, step: float | None, blocked: float | None) -> Rewards:
    """The default rewards with the given ones replaced (None keeps the default)."""
    d = DEFAULT_REWARDS
    return Rewards(
        goal=d.goal if goal is None else goal,
        step=d.step if step is None else step,
        blocked=d.blocked if blocked is None else blocked,
    )


def fig4_main(
    map_name: str,
    alphas: Sequence[float] | None,
    seeds: int,
    episodes: int,
    algorithms: Sequence[str],
    sweep_baselines: bool = False,
    rewards: Rewards = DEFAULT_REWARDS,
    max_steps: int | None = None,
    hyper: dict[str, dict[str, float]] | None = None,
    csv_path: str | None = None,
    plot_path: str | None = None,
    progress: Progress | None = None,
) -> Fig4Report:
    """The Fig. 4 run of ``experiment qrl`` without study options: train, tabulate, write.

    Returns what to print; bad input is a ValueError with a one-line message.
    """
    world = resolve_world(map_name)
    if seeds < 1:
        raise BadValue("seeds", f"must be >= 1, got {seeds}")
    if episodes < 1:
        raise BadValue("episodes", f"must be >= 1, got {episodes}")
    alphas = list(FIG4_ALPHAS) if alphas is None else list(alphas)
    for a in alphas:
        if not 0.0 < a <= 1.0:
            raise BadValue("alphas", f"every stepsize must be in (0, 1], got {a:g}")
    runs = plan(algorithms, alphas, sweep_baselines)
    kwargs: dict = {"rewards": rewards}
    if max_steps is not None:
        if max_steps < 1:
            raise BadValue("max_steps", f"must be >= 1, got {max_steps}")
        kwargs["max_steps"] = max_steps
    for path in (csv_path, plot_path):
        if path and Path(path).exists():
            raise ValueError(f"{path} exists; experiment qrl never overwrites a file (choose another name)")
    if plot_path:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise BadValue("plot_path", "needs matplotlib: pip install 'qubot-fleet[plot]'") from None

    started = time.monotonic()
    results = run_experiment(world, runs, list(range(seeds)), episodes, progress=progress, hyper=hyper, **kwargs)
    intro = (
        f"world {world.name} ({world.rows}x{world.cols}), start {world.start}, goal {world.goal}, "
        f"optimum {world.optimal_moves()} moves; {seeds} seeds x {episodes} episodes; rewards goal "
        f"{rewards.goal:g} step {rewards.step:g} blocked {rewards.blocked:g}; {time.monotonic() - started:.1f} s"
    )
    lines = [table_note(world.optimal_moves())]
    if csv_path:
        try:
            with open(csv_path, "w", newline="", encoding="utf-8") as fh:
                write_csv(results, fh)
        except OSError as exc:
            raise BadValue("csv_path", f"cannot write {csv_path}: {exc}") from None
        lines.append(f"csv: {csv_path}")
    if plot_path:
        try:
            plot_fig4(results, plot_path, title=f"{world.name}: steps per episode ({seeds} seeds)")
        except OSError as exc:
            raise BadValue("plot_path", f"cannot write {plot_path}: {exc}") from None
        lines.append(f"plot: {plot_path}")
    return Fig4Report(intro=intro, rows=table_rows([summarise(r) for r in results]), notes=lines)
