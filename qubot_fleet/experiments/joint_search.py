"""`experiment joint-search`: a group leader's joint-move search, Durr-Hoyer against a scan.

Why: the traffic schedule hands a deadlocked group of k qubots to its leader, who
searches the 5^k joint moves (robot.joint_search).  This measures, per k = 2..7, what
one decision costs quantumly (oracle queries, all of Durr-Hoyer's budget) and
classically (N - 1 comparisons), how often the search finds the true minimum (Wilson
95%), under each noise model given, and the crossover k where the quantum mean falls
below the classical.  The plan and its hypotheses are in docs/traffic-joint.md.

Instances (``make_instance``): k members on the k free cells nearest a random centre
(BFS order), each goal on the far side (the free cell nearest the centre's mirror of the
member, three times as far), one bystander (an occupied cell) beside the group, the
last member idle (goal None) in a quarter of instances; deadlocked (the all-wait move
is ruled out), as when the schedule calls the leader.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from qubot_fleet.progress import Progress
from qubot_fleet.quantum.noise import parse_noise
from qubot_fleet.robot.decision import DecisionQCU
from qubot_fleet.robot.joint_search import choose_joint_move, joint_method
from qubot_fleet.stats import bootstrap_mean, wilson
from qubot_fleet.traffic.joint import BASE, MAX_MEMBERS
from qubot_fleet.world.frontier import bfs_distances
from qubot_fleet.world.grid import Cell, World, load_world

__all__ = [
    "DEFAULT_MAPS",
    "DEFAULT_NOISE",
    "PRESETS",
    "Crossover",
    "Instance",
    "JointReport",
    "JointRow",
    "crossover",
    "crossover_lines",
    "joint_search_experiment",
    "make_instance",
    "open_grid",
    "report_table",
    "resolve_maps",
    "sqrt_fit",
]

# preset: (group sizes, instances per (map, noise, k))
PRESETS: dict[str, tuple[tuple[int, ...], int]] = {"quick": ((2, 3, 4, 5, 6, 7), 20), "full": ((2, 3, 4, 5, 6, 7), 300)}
DEFAULT_MAPS = ("four_rooms", "open-12x12")
DEFAULT_NOISE = ("none", "depolarizing=0.001")
IDLE_SHARE = 0.25
MIRROR = 3.0


def open_grid(rows: int, cols: int) -> World:
    """An obstacle-free floor (``open-RxC``): the group's moves limited only by each other."""
    return World(f"open-{rows}x{cols}", np.zeros((rows, cols), dtype=bool), (0, 0), (rows - 1, cols - 1))


def resolve_maps(names: Sequence[str]) -> list[World]:
    """Shipped names or map files, and ``open-RxC``; ValueError names the bad one."""
    worlds = []
    for name in names:
        if name.startswith("open-"):
            try:
                r, c = (int(x) for x in name[5:].split("x"))
            except ValueError:
                raise ValueError(f"map {name!r}: expected open-ROWSxCOLS") from None
            if min(r, c) < 4:
                raise ValueError(f"map {name!r}: an open grid needs at least 4 x 4 cells")
            worlds.append(open_grid(r, c))
        else:
            try:
                worlds.append(load_world(name))
            except (OSError, ValueError) as exc:
                raise ValueError(f"map {name!r}: {exc}") from None
    return worlds


@dataclass(frozen=True)
class Instance:
    members: tuple[tuple[Cell, Cell | None], ...]
    occupied: tuple[Cell, ...]


def make_instance(world: World, k: int, rng: np.random.Generator) -> Instance:
    """k members clustered round a random centre, goals on the far side (module doc)."""
    free = ~world.blocked
    cells = world.free_cells()
    for _ in range(100):
        centre = cells[int(rng.integers(len(cells)))]
        dist = bfs_distances(free, [centre])
        near = sorted((c for c in cells if np.isfinite(dist[c])), key=lambda c: (dist[c], rng.random()))
        if len(near) >= 3 * k + 2:
            break
    else:
        raise ValueError(f"{world.name}: no region holds a group of {k}")
    group, bystander = near[:k], near[k]
    taken = {*group, bystander}
    members: list[tuple[Cell, Cell | None]] = []
    for i, cell in enumerate(group):
        if i == k - 1 and rng.random() < IDLE_SHARE:
            members.append((cell, None))
            continue
        if cell == centre:
            aim = (centre[0] + rng.normal() * MIRROR, centre[1] + rng.normal() * MIRROR)
        else:
            aim = (centre[0] + MIRROR * (centre[0] - cell[0]), centre[1] + MIRROR * (centre[1] - cell[1]))
        options = [c for c in near[k + 1 :] if c not in taken]
        goal = min(options, key=lambda c: (c[0] - aim[0]) ** 2 + (c[1] - aim[1]) ** 2)
        taken.add(goal)
        members.append((cell, goal))
    return Instance(tuple(members), (bystander,))


@dataclass(frozen=True)
class JointRow:
    """One (map, noise, k) cell of the sweep."""

    map: str
    noise: str
    k: int
    moves: int  # 5^k
    auto: str  # what the leader's rule picks at this size
    decisions: int
    queries_mean: float
    queries_lo: float
    queries_hi: float
    last_mean: float  # queries until the last improvement
    classical: int  # N - 1 comparisons
    found: int
    found_lo: float
    found_hi: float
    valid: int  # chosen moves that obey the traffic rules
    excess_mean: float  # mean cost above the minimum of the legal moves chosen that were not the minimum
    minima_mean: float  # joint moves tied at the least cost
    valid_share: float  # share of the 5^k joint moves that are valid
    ms_mean: float  # wall time per decision (simulator, not a quantum speed-up)


@dataclass(frozen=True)
class Crossover:
    """Smallest k where quantum queries beat the scan: from the mean and its interval's ends."""

    map: str
    noise: str
    k: int | None
    k_lo: int | None  # from the intervals' lower ends (earliest plausible)
    k_hi: int | None  # from their upper ends (latest plausible)
    last_k: int | None  # from the queries to the last improvement
    first_swept: int = 2  # a crossover here may lie below the sweep


@dataclass(frozen=True)
class JointReport:
    rows: tuple[JointRow, ...]
    crossovers: tuple[Crossover, ...]
    seconds: float


def _first(rows: Sequence[JointRow], value: Callable[[JointRow], float]) -> int | None:
    return next((r.k for r in sorted(rows, key=lambda r: r.k) if value(r) < r.classical), None)


def crossover(rows: Sequence[JointRow]) -> Crossover:
    """The crossover of one (map, noise) sweep."""
    return Crossover(
        rows[0].map,
        rows[0].noise,
        _first(rows, lambda r: r.queries_mean),
        _first(rows, lambda r: r.queries_lo),
        _first(rows, lambda r: r.queries_hi),
        _first(rows, lambda r: r.last_mean),
        min(r.k for r in rows),
    )


def joint_search_experiment(
    maps: Sequence[World],
    noises: Sequence[str],
    ks: Sequence[int],
    instances: int,
    seed: int = 0,
    progress: Progress | None = None,
) -> JointReport:
    """Every (map, noise, k): ``instances`` seeded groups, one forced Durr-Hoyer decision each.

    Instance i of (map, k) is the same under every noise model, and so is the search's
    stream: noise is the only difference between two noise rows.
    """
    models = [(spec, parse_noise(spec)) for spec in noises]
    if instances < 1 or any(not 2 <= k <= MAX_MEMBERS for k in ks):
        raise ValueError(f"instances must be >= 1 and every k in 2..{MAX_MEMBERS}")
    t0 = time.perf_counter()
    total, done = len(maps) * len(models) * len(ks) * instances, 0
    rows: list[JointRow] = []
    for mi, world in enumerate(maps):
        for spec, model in models:
            for k in ks:
                queries, last, found, valid, ms, minima, share = [], [], 0, 0, 0.0, 0.0, 0.0
                excess: list[float] = []
                for i in range(instances):
                    inst = make_instance(world, k, np.random.default_rng([seed, mi, k, i]))
                    rng = np.random.default_rng([seed, mi, k, i, 1])
                    decision = DecisionQCU(4, np.random.default_rng([seed, mi, k, i, 2]), noise=model)
                    t = time.perf_counter()
                    c = choose_joint_move(
                        decision, world, inst.members, inst.occupied, rng, deadlocked=True, method="grover"
                    )
                    ms += 1000.0 * (time.perf_counter() - t)
                    queries.append(float(c.oracle_queries))
                    last.append(float(c.queries_to_last_improvement))
                    found += int(c.optimal)
                    valid += int(c.valid)
                    if c.valid and not c.optimal:
                        excess.append(c.cost - c.best_cost)
                    minima += c.minima / instances
                    share += c.valid_moves / c.n_moves / instances
                    done += 1
                    if progress:
                        progress(done, total, text=f"{world.name} {spec} k={k}")
                mean, lo, hi = bootstrap_mean(queries, np.random.default_rng([seed, mi, k]))
                flo, fhi = wilson(found, instances)
                n = BASE**k
                rows.append(
                    JointRow(
                        map=world.name,
                        noise=spec,
                        k=k,
                        moves=n,
                        auto=joint_method(n),
                        decisions=instances,
                        queries_mean=mean,
                        queries_lo=lo,
                        queries_hi=hi,
                        last_mean=float(np.mean(last)),
                        classical=n - 1,
                        found=found,
                        found_lo=flo,
                        found_hi=fhi,
                        valid=valid,
                        excess_mean=float(np.mean(excess)) if excess else 0.0,
                        minima_mean=minima,
                        valid_share=share,
                        ms_mean=ms / instances,
                    )
                )
    groups: dict[tuple[str, str], list[JointRow]] = {}
    for r in rows:
        groups.setdefault((r.map, r.noise), []).append(r)
    return JointReport(tuple(rows), tuple(crossover(g) for g in groups.values()), time.perf_counter() - t0)


def report_table(report: JointReport) -> tuple[list[str], list[list[str]]]:
    """The sweep as one table (header, rows of text)."""
    head = [
        "map",
        "noise",
        "k",
        "5^k",
        "auto",
        "quantum queries",
        "95%",
        "to last impr.",
        "classical N-1",
        "q/c",
        "found min",
        "Wilson 95%",
        "legal chosen",
        "excess cost",
        "minima",
        "legal share",
        "ms",
    ]
    body = [
        [
            r.map,
            r.noise,
            str(r.k),
            str(r.moves),
            r.auto,
            f"{r.queries_mean:.0f}",
            f"{r.queries_lo:.0f}-{r.queries_hi:.0f}",
            f"{r.last_mean:.0f}",
            str(r.classical),
            f"{r.queries_mean / r.classical:.2f}",
            f"{r.found}/{r.decisions}",
            f"{r.found_lo:.3f}-{r.found_hi:.3f}",
            f"{r.valid}/{r.decisions}",
            f"{r.excess_mean:.2f}",
            f"{r.minima_mean:.1f}",
            f"{r.valid_share:.2f}",
            f"{r.ms_mean:.1f}",
        ]
        for r in report.rows
    ]
    return head, body


def crossover_lines(report: JointReport) -> list[str]:
    def k(v: int | None, first: int) -> str:
        return "none" if v is None else f"{v} or less" if v == first and first > 2 else str(v)

    return [
        f"{c.map}, noise {c.noise}: crossover k = {k(c.k, c.first_swept)} (interval {k(c.k_lo, c.first_swept)}"
        f" to {k(c.k_hi, c.first_swept)}; to the last improvement: k = {k(c.last_k, c.first_swept)}); the budget rule "
        "says k = "
        f"{next((j for j in range(2, MAX_MEMBERS + 1) if joint_method(BASE**j) == 'grover'), None)}"
        for c in report.crossovers
    ]


def sqrt_fit(report: JointReport) -> dict[str, float]:
    """Log-log slope of quantum queries against 5^k, per (map, noise): sqrt(N) is 0.5."""
    out: dict[str, float] = {}
    for c in report.crossovers:
        rs = sorted((r for r in report.rows if (r.map, r.noise) == (c.map, c.noise)), key=lambda r: r.k)
        if len(rs) >= 2:
            x = [math.log(r.moves) for r in rs]
            y = [math.log(r.queries_mean) for r in rs]
            out[f"{c.map} {c.noise}"] = float(np.polyfit(x, y, 1)[0])
    return out
