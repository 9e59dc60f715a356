"""`experiment noise`: what noise does to a qubot's decisions, and Table 1 under noise.

Why here and not in the CLI: the sweep, its intervals and its predictions are the results
docs/quantum.md reports, so they are callable (and tested) without argparse.  The plan
(hypotheses, arms, levels, intervals) is in docs/quantum.md, its section on noise.

A. Routes.  At noise strength eps every channel errs with probability about eps per
   operation (``level_noise``); arms: Durr-Hoyer planning at its full budget, at a lean
   budget, and a learned QRL policy measured from the memory QCU's registers.  Success:
   the goal within BOUND_FACTOR x the optimum moves.  Intervals: Wilson 95% for rates,
   percentile bootstrap 95% for mean route lengths.  The planning arms also carry the
   exact predicted rate of decisions that differ from the argmin (robot.decision_model).
B. Table 1 with depolarizing eps per Grover iteration (experiments.noise_table).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from qubot_fleet.experiments.noise_table import TABLE_ACTIONS, TABLE_EPS, NoisyRow, format_table, noisy_row
from qubot_fleet.learning.train import train_batch
from qubot_fleet.progress import Progress
from qubot_fleet.quantum.noise import NoiseModel
from qubot_fleet.robot.decision_model import predicted_differ_rate
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.stats import bootstrap_mean, wilson
from qubot_fleet.world.grid import World

__all__ = [
    "ARMS",
    "LEVELS",
    "PRESETS",
    "NoisePreset",
    "NoiseReport",
    "RouteRun",
    "RouteSummary",
    "level_noise",
    "noise_experiment",
    "report_tables",
    "route_experiment",
    "run_route",
    "summarise_routes",
    "write_csv",
]

LEVELS: tuple[float, ...] = (0.0, 0.001, 0.01, 0.03, 0.1, 0.3)
ARMS: tuple[str, ...] = ("plan", "plan-lean", "policy")


@dataclass(frozen=True)
class NoisePreset:
    """What `experiment noise` runs unless a flag says otherwise."""

    seeds: int
    levels: tuple[float, ...]
    arms: tuple[str, ...]
    table_eps: tuple[float, ...]
    trials: int


PRESETS = {
    # every arm at every level, 20 seeds: the docs' figures (about 6 minutes)
    "full": NoisePreset(20, LEVELS, ARMS, TABLE_EPS, 200),
    # a first look in under 30 s: the lean planner (8 queries a decision, where noise
    # shows first) and the learned policy, no noise against strong noise; the full
    # planner's 51 noisy queries a decision cost ~6 s of CPU per route
    "quick": NoisePreset(3, (0.0, 0.03, 0.1), ("plan-lean", "policy"), (0.0, 1e-3), 50),
}
LEAN_BUDGET = 8  # Durr-Hoyer queries per decision in the plan-lean arm (full: 51 for 4 actions)
BOUND_FACTOR = 2  # success: the goal within 2 x the optimal number of moves
POLICY = ("qrl", 400, 0.1)  # learner, episodes, alpha: 20/20 seeds learn the optimum noise-free
GATE_TIME = 50e-9
MEMORY_TIME = 1e-6  # 20 gate times in the memory QCU before the bus moves a register


def level_noise(eps: float) -> NoiseModel:
    """Noise strength eps: depolarizing eps per gate, T1 = T2 with decay eps per gate time."""
    if eps == 0.0:
        return NoiseModel(gate_time=GATE_TIME, memory_time=MEMORY_TIME)
    t = -GATE_TIME / math.log1p(-eps)
    return NoiseModel(depolarizing=eps, t1=t, t2=t, gate_time=GATE_TIME, memory_time=MEMORY_TIME)


@dataclass(frozen=True)
class RouteRun:
    """One seed's walk in one arm at one noise level."""

    arm: str
    eps: float
    seed: int
    moves: int
    success: bool
    decisions: int
    differed: int
    predicted: float  # sum over decisions of the exact P(differ): expected `differed`
    oracle_queries: int
    gates: int
    measurements: int
    bus_pairs: int


@dataclass(frozen=True)
class RouteSummary:
    arm: str
    eps: float
    runs: int
    successes: int
    success_lo: float
    success_hi: float
    mean_moves: float
    moves_lo: float
    moves_hi: float
    decisions: int
    differed: int
    differ_lo: float
    differ_hi: float
    predicted_rate: float  # nan for the policy arm
    queries_per_decision: float
    gates_per_decision: float

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


class _Predictions:
    """Exact P(differ) per (cost pattern, noise, budget), cached: patterns repeat along a route."""

    def __init__(self) -> None:
        self._cache: dict[tuple, float] = {}

    def __call__(self, costs: np.ndarray, noise: NoiseModel, budget: int | None) -> float:
        key = (tuple(np.round(costs - costs.min(), 9)), noise, budget)
        if key not in self._cache:
            self._cache[key] = predicted_differ_rate(costs, noise, budget)
        return self._cache[key]


def run_route(
    world: World,
    arm: str,
    eps: float,
    seed: int,
    amplitudes: np.ndarray | None = None,
    predict: Callable[[np.ndarray, NoiseModel, int | None], float] | None = None,
) -> RouteRun:
    """Walk from the world's start to its goal in ``arm`` at noise ``eps`` (see module doc)."""
    if arm not in ARMS:
        raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
    noise = level_noise(eps)
    budget = LEAN_BUDGET if arm == "plan-lean" else None
    robot = Qubot(world, world.start, seed=seed, depolarizing=eps, noise=noise, decision_budget=budget)
    bound = BOUND_FACTOR * world.optimal_moves(world.start, world.goal)
    dist = world.distances_to(world.goal)
    if arm == "policy":
        if amplitudes is None:
            raise ValueError("the policy arm needs the learned amplitudes")
        robot.store_amplitudes(amplitudes)
    moves, predicted = 0, 0.0
    while robot.cell != world.goal and moves < bound:
        if arm == "policy":
            move, _ = robot.policy_step(robot.cell)
            robot.cell = move.after
        else:
            costs = robot.action_costs(dist)
            if predict is not None:
                predicted += predict(costs, noise, budget)
            robot.plan_step(costs)
        moves += 1
    stats = robot.mqcu.decision.stats()
    return RouteRun(
        arm,
        float(eps),
        int(seed),
        moves,
        robot.cell == world.goal,
        stats["decisions"] if arm != "policy" else moves,
        stats["differed"],
        predicted,
        stats["oracle_queries"],
        stats["gates"] + robot.controller.cnots * (arm == "policy"),
        stats["measurements"] + robot.actuator.measurements * (arm == "policy"),
        robot.mqcu.bus.pairs_used,
    )


def route_experiment(
    world: World,
    levels: Sequence[float] = LEVELS,
    seeds: Sequence[int] = tuple(range(20)),
    arms: Sequence[str] = ARMS,
    progress: Progress | None = None,
) -> list[RouteRun]:
    """Every (arm, level, seed); the policy is trained once per seed, noise-free (one batch)."""
    amplitudes: dict[int, np.ndarray] = {}
    if "policy" in arms:
        algorithm, episodes, alpha = POLICY
        batch = train_batch(world, algorithm, episodes, alpha, list(seeds))
        if batch.amplitudes is None:
            raise RuntimeError(f"{algorithm} kept no amplitudes to act from")
        amplitudes = {int(s): batch.amplitudes[i].reshape(world.n_states, -1) for i, s in enumerate(seeds)}
    predict = _Predictions()
    runs: list[RouteRun] = []
    total = len(arms) * len(levels) * len(seeds)
    for arm in arms:
        for eps in levels:
            for s in seeds:
                runs.append(run_route(world, arm, eps, int(s), amplitudes.get(int(s)), predict))
                if progress:
                    progress(len(runs), total, text=f"{arm} eps={eps:g}")
    return runs


def summarise_routes(runs: Sequence[RouteRun], seed: int = 0) -> list[RouteSummary]:
    rng = np.random.default_rng(seed)
    out = []
    keys = sorted({(r.arm, r.eps) for r in runs}, key=lambda k: (ARMS.index(k[0]), k[1]))
    for arm, eps in keys:
        rs = [r for r in runs if r.arm == arm and r.eps == eps]
        ok = sum(r.success for r in rs)
        mean, lo, hi = bootstrap_mean([r.moves for r in rs if r.success], rng)
        dec = sum(r.decisions for r in rs)
        dif = sum(r.differed for r in rs)
        dlo, dhi = wilson(dif, dec)
        planning = arm != "policy"
        out.append(
            RouteSummary(
                arm,
                eps,
                len(rs),
                ok,
                *wilson(ok, len(rs)),
                mean,
                lo,
                hi,
                dec,
                dif if planning else 0,
                dlo if planning else math.nan,
                dhi if planning else math.nan,
                sum(r.predicted for r in rs) / dec if planning and dec else math.nan,
                sum(r.oracle_queries for r in rs) / dec if dec else 0.0,
                sum(r.gates for r in rs) / dec if dec else 0.0,
            )
        )
    return out


def format_routes(rows: Sequence[RouteSummary]) -> tuple[list[str], list[list[str]]]:
    """The route table: (header, rows) for the terminal UI."""
    head = [
        "arm",
        "eps",
        "success",
        "95% Wilson",
        "moves",
        "95% bootstrap",
        "decisions",
        "differed",
        "95% Wilson",
        "predicted",
        "queries/dec",
        "gates/dec",
    ]
    table = [head]
    for r in rows:
        planning = r.arm != "policy"
        table.append(
            [
                r.arm,
                f"{r.eps:g}",
                f"{r.successes}/{r.runs}",
                f"[{r.success_lo:.2f}, {r.success_hi:.2f}]",
                "-" if math.isnan(r.mean_moves) else f"{r.mean_moves:.1f}",
                "-" if math.isnan(r.moves_lo) else f"[{r.moves_lo:.1f}, {r.moves_hi:.1f}]",
                str(r.decisions),
                f"{r.differed}" if planning else "-",
                f"[{r.differ_lo:.3f}, {r.differ_hi:.3f}]" if planning else "-",
                f"{r.predicted_rate:.2g}" if planning else "-",
                f"{r.queries_per_decision:.1f}",
                f"{r.gates_per_decision:.0f}",
            ]
        )
    return table[0], table[1:]


@dataclass(frozen=True)
class NoiseReport:
    """Everything `experiment noise` prints, writes and draws."""

    runs: list[RouteRun]
    routes: list[RouteSummary]
    table: list[NoisyRow]


def noise_experiment(
    world: World,
    levels: Sequence[float] = LEVELS,
    seeds: Sequence[int] = tuple(range(20)),
    arms: Sequence[str] = ARMS,
    table_eps: Sequence[float] = TABLE_EPS,
    trials: int = 200,
    progress: Progress | None = None,
) -> NoiseReport:
    """Part A over ``arms`` x ``levels`` x ``seeds``, then part B (seed 0) over TABLE_ACTIONS x ``table_eps``."""
    if bad := [a for a in arms if a not in ARMS]:
        raise ValueError(f"unknown arm {bad[0]!r}; arms: {' '.join(ARMS)}")
    if any(not 0.0 <= e < 1.0 for e in (*levels, *table_eps)):
        raise ValueError("noise strengths must be in [0, 1)")
    runs = route_experiment(world, levels, seeds, arms, progress)
    rng = np.random.default_rng(0)
    table = [noisy_row(a, e, trials, rng) for a in TABLE_ACTIONS for e in table_eps]
    return NoiseReport(runs, summarise_routes(runs), table)


def report_tables(report: NoiseReport, world: World, wide: bool = True) -> list[tuple[str, list[str], list[list[str]]]]:
    """The two tables `experiment noise` prints: (title, header, rows) each; Table 1 with
    every column when `wide`, else the columns that fit 80."""
    seeds = len({r.seed for r in report.runs})
    return [
        (
            f"A. routes {world.start} -> {world.goal} on {world.name}, {seeds} seeds per arm and level; "
            f"success = goal within {BOUND_FACTOR} x optimum",
            *format_routes(report.routes),
        ),
        (
            "B. Table 1 with depolarizing eps per Grover iteration (q*: expected queries per state at the best j)",
            *format_table(report.table, wide),
        ),
    ]


def write_csv(path: str, rows: Sequence[RouteSummary | NoisyRow], force: bool = False) -> None:
    """One row per summary; refuses to overwrite an existing file (mode 'x') unless `force`."""
    dicts = [r.as_dict() for r in rows]
    with open(path, "w" if force else "x", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(dicts[0]))
        writer.writeheader()
        writer.writerows(dicts)
