"""One-shot MAPF against the optimum: each planner's success rate and sum-of-costs ratio
to optimal CBS on seeded small instances (docs/traffic-mapf.md has the hypotheses and
the analysis plan, written before the first run).

An instance is a size x size map with ``obstacles`` of its cells blocked at random (the
largest component kept), ``agents`` distinct starts and distinct goals drawn from its
free cells; all from one seed per (size, agents, instance). Every planner is run on the
same instances: one-shot prioritized planning, and the step planners run to completion
(every agent on its goal at one tick) within ``step_limit`` ticks. A planner succeeds
when it answers paths that have no vertex or swap conflict. CBS, with a node budget, is
the optimum; an instance it does not solve within the budget has no ratio (and is
counted, as the grid's blind spot).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.experiments.planners import ALL_PLANNERS as STEP_PLANNERS
from qubot_fleet.progress import Progress
from qubot_fleet.stats import bootstrap_ci, wilson
from qubot_fleet.traffic.cbs import solve_cbs
from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.instance import Instance, Solution
from qubot_fleet.traffic.prioritized import plan_prioritized
from qubot_fleet.traffic.stepping import run_to_completion
from qubot_fleet.world.mapf_maps import random_map

__all__ = [
    "HEADERS",
    "PLANNERS",
    "QUICK",
    "OneShotConfig",
    "Summary",
    "Trial",
    "known_planners",
    "make_instance",
    "plot",
    "run_study",
    "summarize",
    "table_rows",
    "title",
]

PLANNERS = ("prioritized", "pibt", "rhcr")  # every name but "prioritized" is a step planner


@dataclass(frozen=True)
class OneShotConfig:
    agents: tuple[int, ...] = (2, 4, 6, 8)
    sizes: tuple[int, ...] = (8, 12, 16)
    instances: int = 20
    seed: int = 0
    obstacles: float = 0.2
    cbs_nodes: int = 2000
    step_limit: int = 256
    planners: tuple[str, ...] = PLANNERS


QUICK = OneShotConfig(agents=(2, 4), sizes=(8,), instances=4, cbs_nodes=500)


@dataclass(frozen=True)
class Trial:
    size: int
    agents: int
    instance: int
    planner: str  # "cbs" for the reference
    status: str
    cost: int | None
    optimal: int | None  # CBS's cost on the same instance, None when CBS did not solve it

    @property
    def ratio(self) -> float | None:
        if self.cost is None or self.optimal is None or self.status != "solved":
            return None
        return self.cost / self.optimal if self.optimal else 1.0


def known_planners() -> tuple[str, ...]:
    """What the study can run: one-shot prioritized planning and every step planner."""
    return ("prioritized", *STEP_PLANNERS)


def make_instance(size: int, agents: int, seed: int, obstacles: float) -> Instance:
    world = random_map(size, size, obstacles, seed)
    floor = Floor(world)
    if 2 * agents > len(floor.cells):
        raise ValueError(f"{agents} agents do not fit a {size}x{size} map with {len(floor.cells)} free cells")
    rng = np.random.default_rng((seed, 1))
    cells = floor.cells
    starts = tuple(cells[int(k)] for k in rng.permutation(len(cells))[:agents])
    goals = tuple(cells[int(k)] for k in rng.permutation(len(cells))[:agents])
    return Instance(floor, starts, goals)


def _solve(name: str, instance: Instance, config: OneShotConfig, seed: int) -> Solution:
    if name == "prioritized":
        out = plan_prioritized(instance)
    else:
        out = run_to_completion(STEP_PLANNERS[name](instance.floor, seed), instance, config.step_limit)
    if out.solved and out.paths is not None and instance.conflicts(out.paths).classic:
        return replace(out, status="failed", reason="paths with vertex or swap conflicts")
    return out


def run_study(config: OneShotConfig, progress: Progress | None = None) -> list[Trial]:
    """Every (size, agents, instance): CBS, then each planner."""
    cells = [(s, k, i) for s in config.sizes for k in config.agents for i in range(config.instances)]
    trials: list[Trial] = []
    for done, (size, agents, i) in enumerate(cells):
        seed = int(np.random.default_rng((config.seed, size, agents, i)).integers(2**31))
        instance = make_instance(size, agents, seed, config.obstacles)
        ref = solve_cbs(instance, config.cbs_nodes)
        optimal = ref.cost if ref.solved else None
        trials.append(Trial(size, agents, i, "cbs", ref.status, ref.cost, optimal))
        for name in config.planners:
            out = _solve(name, instance, config, seed)
            trials.append(Trial(size, agents, i, name, out.status, out.cost, optimal))
        if progress is not None:
            progress(done + 1, len(cells))
    return trials


@dataclass(frozen=True)
class Summary:
    planner: str
    agents: int
    size: int | None  # None: pooled over sizes
    n: int
    solved: int
    success_lo: float
    success_hi: float
    ratios: int  # instances with a ratio (both this planner and CBS solved)
    ratio_mean: float | None
    ratio_lo: float | None
    ratio_hi: float | None

    @property
    def success(self) -> float:
        return self.solved / self.n if self.n else 0.0


def summarize(trials: Sequence[Trial], *, by_size: bool = False, seed: int = 0) -> list[Summary]:
    """Per planner (CBS included) and agent count, pooled over sizes or per size: the
    success rate with its 95% Wilson interval, the mean ratio with its 95% percentile
    bootstrap interval (stats.DEFAULT_BOOTSTRAP resamples)."""
    keys = sorted({(t.planner, t.agents, t.size if by_size else None) for t in trials}, key=_order)
    out = []
    for planner, agents, size in keys:
        group = [t for t in trials if t.planner == planner and t.agents == agents and (size is None or t.size == size)]
        k = sum(t.status == "solved" for t in group)
        lo, hi = wilson(k, len(group))
        ratios = [r for t in group if (r := t.ratio) is not None]
        mean = rlo = rhi = None
        if ratios:
            mean = float(np.mean(ratios))
            rlo, rhi = bootstrap_ci(ratios, statistic=np.mean, seed=seed)
        out.append(Summary(planner, agents, size, len(group), k, lo, hi, len(ratios), mean, rlo, rhi))
    return out


def _order(key: tuple[str, int, int | None]) -> tuple[int, int, int]:
    planner, agents, size = key
    rank = ["cbs", *PLANNERS].index(planner) if planner in ["cbs", *PLANNERS] else 99
    return rank, agents, size or 0


HEADERS = ["planner", "agents", "size", "solved", "success (95% Wilson)", "ratios", "SOC / optimal (95% bootstrap)"]


def table_rows(summaries: Sequence[Summary]) -> list[list[Any]]:
    rows = []
    for s in summaries:
        ratio = "-" if s.ratio_mean is None else f"{s.ratio_mean:.3f} [{s.ratio_lo:.3f}, {s.ratio_hi:.3f}]"
        rows.append(
            [
                s.planner,
                s.agents,
                "all" if s.size is None else s.size,
                f"{s.solved}/{s.n}",
                f"{s.success:.2f} [{s.success_lo:.2f}, {s.success_hi:.2f}]",
                s.ratios,
                ratio,
            ]
        )
    return rows


def plot(path: str | Path, summaries: Sequence[Summary]) -> None:
    """Success and cost ratio against agents, one line per planner (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6))
    names = list(dict.fromkeys(s.planner for s in summaries if s.size is None))
    for k, planner in enumerate(names):
        style = {"marker": "o", "capsize": 3, "label": planner, "color": f"C{k}"}
        shift = 0.06 * (k - (len(names) - 1) / 2)  # side by side: equal figures do not hide each other
        rows = [s for s in summaries if s.planner == planner and s.size is None]
        x = [s.agents + shift for s in rows]
        y = [s.success for s in rows]
        err = [[a - s.success_lo for a, s in zip(y, rows)], [s.success_hi - a for a, s in zip(y, rows)]]
        left.errorbar(x, y, yerr=err, **style)
        with_ratio = [s for s in rows if s.ratio_mean is not None and s.ratio_lo is not None and s.ratio_hi is not None]
        if with_ratio and planner != "cbs":
            m = [float(s.ratio_mean or 0.0) for s in with_ratio]
            lo = [a - float(s.ratio_lo or 0.0) for a, s in zip(m, with_ratio)]
            hi = [float(s.ratio_hi or 0.0) - a for a, s in zip(m, with_ratio)]
            right.errorbar([s.agents + shift for s in with_ratio], m, yerr=[lo, hi], **style)
    left.set_xlabel("agents")
    left.set_ylabel("success rate")
    left.set_ylim(-0.05, 1.05)
    right.set_xlabel("agents")
    right.set_ylabel("sum of costs / optimal (CBS)")
    right.axhline(1.0, color="grey", linestyle="--")
    left.legend()
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def title(config: OneShotConfig) -> str:
    sizes = ", ".join(f"{n}x{n}" for n in config.sizes)
    return (
        f"one-shot MAPF vs optimal CBS: {config.instances} instances per cell on {sizes} maps"
        f" ({config.obstacles:.0%} obstacles), seed {config.seed}, CBS budget {config.cbs_nodes} nodes,"
        f" step limit {config.step_limit}"
    )
