"""Where Grover pays: macro-action navigation on large maps, measured.

Why: the paper's O(N^2) -> O(N sqrt N) claim needs many actions per decision; a grid
world has four.  Here the actions are waypoints (robot/waypoints.py: every free cell
within R moves), so N_a runs from ~10 to ~10^5 with R, and every decision is a
Durr-Hoyer search over N_a values (dense state vector up to 4096 states, the exact
subspace path beyond).  Two measurements:

* decisions: at the same random free cells for every R, oracle queries per decision
  against the N_a - 1 comparisons of a classical scan, the queries until the last
  improvement (what an oracle that knew when to stop would pay), how often the true
  minimum was found (Wilson 95% interval), and the crossover N_a where the quantum
  cost falls below the classical one (measured, beside the budget formula's);
* routes: start to goal on generated maps (one per seed), per R: moves against the
  optimum, total oracle queries against total classical comparisons (95% t-intervals
  over seeds).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qubot_fleet.progress import Progress
from qubot_fleet.quantum.exact import DENSE_AUTO_MAX, register_size
from qubot_fleet.quantum.search import durr_hoyer_budget, durr_hoyer_expected, grover_pays
from qubot_fleet.robot.waypoints import WaypointPlanner, waypoint_route
from qubot_fleet.stats import t_halfwidth, wilson
from qubot_fleet.world.grid import World
from qubot_fleet.world.largemaps import generate_map

__all__ = [
    "DEFAULT_RADII",
    "DEFAULT_ROUTE_RADII",
    "PRESETS",
    "Crossover",
    "DecisionRow",
    "NavigatePreset",
    "RouteRow",
    "budget_crossover",
    "crossover_line",
    "decision_sweep",
    "decision_table",
    "expected_crossover",
    "measured_crossover",
    "plot_grover_navigate",
    "route_sweep",
    "route_table",
    "route_title",
]

DEFAULT_RADII = (2, 3, 5, 7, 10, 14, 20, 28, 40, 57, 80, 113, 160, 226)
DEFAULT_ROUTE_RADII = (1, 2, 4, 8, 16, 32, 64)


@dataclass(frozen=True)
class NavigatePreset:
    """What `experiment grover-navigate` runs unless a flag says otherwise."""

    size: int
    radii: tuple[int, ...]
    decisions: int
    route_size: int
    route_radii: tuple[int, ...]
    seeds: int


PRESETS = {
    "full": NavigatePreset(512, DEFAULT_RADII, 100, 256, DEFAULT_ROUTE_RADII, 10),
    # under 30 s: radii up to 57 (N_a ~ 4500, past the budget crossover at 741) on a smaller map
    "quick": NavigatePreset(160, (2, 5, 10, 20, 28, 40, 57), 20, 96, (1, 4, 16, 32), 2),
}


@dataclass(frozen=True)
class DecisionRow:
    radius: int
    decisions: int
    actions_mean: float
    actions_min: int
    actions_max: int
    queries_mean: float
    queries_sd: float
    last_improvement_mean: float
    classical_mean: float  # mean N_a - 1
    found: int  # decisions that found the minimum value
    success_low: float  # Wilson 95% interval of found / decisions
    success_high: float
    method: str  # 'dense', 'subspace' or 'mixed' (by register size)
    seconds: float

    @property
    def success(self) -> float:
        return self.found / self.decisions

    @property
    def quantum_over_classical(self) -> float:
        return self.queries_mean / self.classical_mean if self.classical_mean else math.inf


@dataclass(frozen=True)
class Crossover:
    """N_a where oracle queries per decision fall below N_a - 1 comparisons.

    `measured` is the sweep's mean queries against its mean N_a - 1, interpolated in log N_a;
    every decision spends exactly its budget, so this is the budget formula averaged over
    the cells of a row, and it agrees with `budget` by construction (a concave budget
    averaged over cells sits a little under the budget of the mean: Jensen), not as
    independent evidence.  The budget buys success >= 1/2 only; Durr and Hoyer's bound on
    the expected queries, half the budget, crosses N_a - 1 much earlier (`expected`)."""

    measured: float | None  # mean budget spent against mean N_a - 1, None if not bracketed
    budget: int  # smallest N with durr_hoyer_budget(N) <= N - 1
    expected: int  # smallest N with durr_hoyer_expected(N) <= N - 1
    last_improvement: float | None  # the same for the queries until the last improvement


@dataclass(frozen=True)
class RouteRow:
    radius: int
    seeds: int
    reached: int
    moves_mean: float
    optimal_mean: float
    decisions_mean: float
    actions_mean: float
    queries_mean: float
    queries_ci: float  # half-width, 95% t-interval over seeds
    classical_mean: float
    classical_ci: float
    wrong_decisions: int
    seconds: float


def decision_sweep(
    world: World,
    radii: Sequence[int],
    rng: np.random.Generator,
    *,
    decisions: int = 100,
    method: str = "auto",
    progress: Progress | None = None,
) -> list[DecisionRow]:
    """``decisions`` Durr-Hoyer decisions per radius, at the same random free cells."""
    free = np.argwhere(~world.blocked)
    cells = [tuple(int(v) for v in free[i]) for i in rng.choice(len(free), size=decisions, replace=True)]
    rows = []
    for radius in radii:
        planner = WaypointPlanner(world, int(radius))
        t0 = time.perf_counter()
        ds = []
        for k, cell in enumerate(cells):
            if cell == planner.goal:
                continue
            ds.append(planner.decide(cell, rng, method=method))  # type: ignore[arg-type]
            if progress and k % 10 == 0:
                progress(text=f"decisions R={radius}: {k + 1}/{len(cells)}")
        n_a = np.array([d.n_actions for d in ds])
        q = np.array([d.oracle_queries for d in ds], dtype=float)
        found = sum(d.found_minimum for d in ds)
        dense = [register_size(int(a)) <= DENSE_AUTO_MAX for a in n_a]
        kind = method if method != "auto" else "dense" if all(dense) else "subspace" if not any(dense) else "mixed"
        lo, hi = wilson(found, len(ds))
        rows.append(
            DecisionRow(
                int(radius),
                len(ds),
                float(n_a.mean()),
                int(n_a.min()),
                int(n_a.max()),
                float(q.mean()),
                float(q.std(ddof=1)) if len(ds) > 1 else 0.0,
                float(np.mean([d.queries_to_last_improvement for d in ds])),
                float(n_a.mean() - 1),
                int(found),
                lo,
                hi,
                kind,
                time.perf_counter() - t0,
            )
        )
    return rows


def budget_crossover(limit: int = 10**6) -> int:
    """The smallest N whose Durr-Hoyer budget is at most the N - 1 classical comparisons."""
    for n in range(2, limit):
        if grover_pays(n):
            return n
    raise ValueError(f"no crossover below {limit}")


def expected_crossover(limit: int = 10**6) -> int:
    """The smallest N whose expected-queries bound is at most the N - 1 comparisons."""
    for n in range(2, limit):
        if durr_hoyer_expected(n) <= n - 1:
            return n
    raise ValueError(f"no crossover below {limit}")


def _interpolate(xs: Sequence[float], quantum: Sequence[float], classical: Sequence[float]) -> float | None:
    """N_a where log(quantum) - log(classical) changes sign from + to -, linear in log N_a."""
    f = [math.log(q) - math.log(c) for q, c in zip(quantum, classical)]
    for i in range(len(xs) - 1):
        if f[i] > 0 >= f[i + 1]:
            lx0, lx1 = math.log(xs[i]), math.log(xs[i + 1])
            return math.exp(lx0 + (lx1 - lx0) * f[i] / (f[i] - f[i + 1]))
    return None


def measured_crossover(rows: Sequence[DecisionRow]) -> Crossover:
    """The crossover from the sweep's means (rows sorted by N_a)."""
    rs = sorted((r for r in rows if r.classical_mean > 0), key=lambda r: r.actions_mean)
    xs = [r.actions_mean for r in rs]
    cl = [r.classical_mean for r in rs]
    return Crossover(
        _interpolate(xs, [r.queries_mean for r in rs], cl),
        budget_crossover(),
        expected_crossover(),
        _interpolate(xs, [max(r.last_improvement_mean, 1e-9) for r in rs], cl),
    )


def route_sweep(
    radii: Sequence[int],
    seeds: int,
    *,
    size: int = 256,
    obstacles: float = 0.2,
    method: str = "auto",
    progress: Progress | None = None,
) -> list[RouteRow]:
    """One generated size x size map per seed, a route start -> goal per radius."""
    results: dict[int, list[Any]] = {int(r): [] for r in radii}
    seconds = dict.fromkeys(results, 0.0)
    for seed in range(seeds):
        world = generate_map(size, size, obstacles=obstacles, seed=seed)
        for radius in results:
            if progress:
                progress(text=f"routes: seed {seed + 1}/{seeds}, R={radius}")
            t0 = time.perf_counter()
            planner = WaypointPlanner(world, radius)
            rng = np.random.default_rng([seed, radius])
            results[radius].append(waypoint_route(planner, world.start, rng, method=method))
            seconds[radius] += time.perf_counter() - t0
    rows = []
    for radius, rs in results.items():
        q = [float(r.oracle_queries) for r in rs]
        c = [float(r.classical_comparisons) for r in rs]
        rows.append(
            RouteRow(
                radius,
                len(rs),
                sum(r.reached for r in rs),
                float(np.mean([r.moves for r in rs])),
                float(np.mean([r.optimal_moves for r in rs])),
                float(np.mean([r.decisions for r in rs])),
                float(np.mean([r.mean_actions for r in rs])),
                float(np.mean(q)),
                t_halfwidth(q),
                float(np.mean(c)),
                t_halfwidth(c),
                sum(r.wrong_decisions for r in rs),
                seconds[radius],
            )
        )
    return rows


def decision_table(rows: Sequence[DecisionRow]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of the decision sweep, as printed and as in the docs."""
    head = ["R", "N_a mean", "N_a range", "path", "queries/decision", "budget(N_a mean)", "to last improvement"]
    head += ["classical N_a-1", "quantum/classical", "found minimum", "Wilson 95%"]
    cells = [
        [
            str(r.radius),
            f"{r.actions_mean:.0f}",
            f"{r.actions_min}-{r.actions_max}",
            r.method,
            f"{r.queries_mean:.0f}",
            str(durr_hoyer_budget(round(r.actions_mean))),
            f"{r.last_improvement_mean:.0f}",
            f"{r.classical_mean:.0f}",
            f"{r.quantum_over_classical:.2f}",
            f"{r.found}/{r.decisions}",
            f"{r.success_low:.3f}-{r.success_high:.3f}",
        ]
        for r in rows
    ]
    return head, cells


def route_table(rows: Sequence[RouteRow]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of the route sweep."""
    head = ["R", "reached", "moves", "optimal", "decisions", "N_a mean", "oracle queries", "classical comparisons"]
    head += ["quantum/classical", "wrong decisions"]
    cells = [
        [
            str(r.radius),
            f"{r.reached}/{r.seeds}",
            f"{r.moves_mean:.1f}",
            f"{r.optimal_mean:.1f}",
            f"{r.decisions_mean:.1f}",
            f"{r.actions_mean:.0f}",
            f"{r.queries_mean:.0f} +- {r.queries_ci:.0f}",
            f"{r.classical_mean:.0f} +- {r.classical_ci:.0f}",
            f"{r.queries_mean / r.classical_mean:.2f}",
            str(r.wrong_decisions),
        ]
        for r in rows
    ]
    return head, cells


def crossover_line(crossover: Crossover) -> str:
    """Where Grover's queries fall below the classical comparisons, each named for what it is."""
    spent = "not bracketed" if crossover.measured is None else f"{crossover.measured:.0f}"
    last = "not bracketed" if crossover.last_improvement is None else f"{crossover.last_improvement:.0f}"
    return (
        f"crossover N_a: budget (p >= 1/2) {crossover.budget} (the sweep's mean budget spent: {spent}, "
        f"the same formula averaged); expected-queries bound {crossover.expected}; "
        f"until the last improvement {last}"
    )


def route_title(routes: Sequence[RouteRow]) -> str:
    return f"routes start -> goal, {routes[0].seeds} generated maps (mean +- 95% CI over maps)"


def plot_grover_navigate(
    rows: Sequence[DecisionRow], crossover: Crossover, routes: Sequence[RouteRow], path: str
) -> None:
    """Left: queries per decision against N_a; right: a route's totals against R."""
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.4))
    x = np.array([r.actions_mean for r in rows])
    grid = np.logspace(0.5, math.log10(max(x.max(), 10) * 1.5), 200)
    ax.loglog(grid, [durr_hoyer_budget(round(g)) for g in grid], "-", color="0.6", label="Durr-Hoyer budget")
    ax.errorbar(x, [r.queries_mean for r in rows], yerr=[r.queries_sd for r in rows], fmt="o", label="measured")
    ax.loglog(x, [r.last_improvement_mean for r in rows], "^:", label="until the last improvement")
    ax.loglog(grid, grid - 1, "--", color="k", label="classical  N_a - 1")
    ax.axvline(crossover.budget, color="0.4", linestyle=":", label=f"budget crossover {crossover.budget}")
    ax.axvline(crossover.expected, color="C2", linestyle="-.", label=f"expected-queries bound {crossover.expected}")
    ax.set_xlabel("waypoints per decision  N_a")
    ax.set_ylabel("oracle queries / comparisons per decision")
    ax.set_title("one macro-action decision")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    rad = [r.radius for r in routes]
    bx.errorbar(
        rad, [r.queries_mean for r in routes], yerr=[r.queries_ci for r in routes], fmt="o-", label="oracle queries"
    )
    bx.errorbar(
        rad, [r.classical_mean for r in routes], yerr=[r.classical_ci for r in routes], fmt="s--", label="comparisons"
    )
    bx.set_xscale("log", base=2)
    bx.set_yscale("log")
    bx.set_xlabel("radius R (moves)")
    bx.set_ylabel("per route, start to goal")
    moves = routes[0].optimal_mean if routes else 0
    bx.set_title(f"a route of ~{moves:.0f} moves (mean of {routes[0].seeds if routes else 0} maps, 95% CI)")
    bx.grid(True, which="both", alpha=0.3)
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
