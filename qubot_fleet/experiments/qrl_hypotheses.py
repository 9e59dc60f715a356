"""The tests of the plan (docs/learning.md) on a finished study: H1, H2, H3, all pairs,
Q4, each family Holm-corrected, and the verdicts they imply.

Why a module of its own: the families, their members and the verdict rules are fixed
by the plan before the run; keeping them apart from the runner and the report means
the numbers cannot choose their own test.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import combinations

import numpy as np

from qubot_fleet.experiments.coop_study import CoopOutcomes
from qubot_fleet.experiments.qrl_config import CLASSICAL
from qubot_fleet.experiments.qrl_measures import SeedOutcomes, censored
from qubot_fleet.experiments.qrl_study import StudyResult
from qubot_fleet.stats import fisher_exact, holm, mann_whitney_u

__all__ = ["LEVEL", "TestResult", "Verdicts", "early_stop_check", "early_stop_pilot", "run_tests"]

LEVEL = 0.05  # family-wise, after Holm
H1_SMALL_MAX = 0.10
H1_SMALL_FRACTION = 0.9  # part a: at least 18 of 20 at every small alpha


@dataclass(frozen=True)
class TestResult:
    """One test. ``better`` names the side the measure favours (fewer moves, more
    converged, fewer lock-ins), '' when equal; significant means Holm-adjusted p < LEVEL."""

    family: str
    world: str
    slip: float
    a: str
    b: str
    measure: str
    detail: str
    statistic: float
    p: float
    p_holm: float = 1.0
    better: str = ""

    @property
    def significant(self) -> bool:
        return self.p_holm < LEVEL

    def to_json(self) -> dict:
        return {**asdict(self), "significant": self.significant}


def _label(o: SeedOutcomes) -> str:
    return f"{o.algorithm}@{o.alpha:g}"


def _fisher(family: str, a: SeedOutcomes, b: SeedOutcomes, what: str) -> TestResult:
    """Fisher on converged counts (what='converged') or on lock-in counts."""
    ka = int((a.converged > 0).sum()) if what == "converged" else int(a.lockin.sum())
    kb = int((b.converged > 0).sum()) if what == "converged" else int(b.lockin.sum())
    p = fisher_exact(ka, a.n - ka, kb, b.n - kb)
    more_is_better = what == "converged"
    better = "" if ka * b.n == kb * a.n else (_label(a) if (ka * b.n > kb * a.n) == more_is_better else _label(b))
    return TestResult(
        family, a.world, a.slip, _label(a), _label(b), what, f"{ka}/{a.n} vs {kb}/{b.n}", ka - kb, p, 1.0, better
    )


def _rank(family: str, a: SeedOutcomes, b: SeedOutcomes, what: str) -> TestResult:
    """Mann-Whitney on moves or episodes to converge, non-converged seeds censored."""
    xa = censored(a.moves_to_converge if what == "moves" else a.converged, a.converged)
    xb = censored(b.moves_to_converge if what == "moves" else b.converged, b.converged)
    u, p = mann_whitney_u(xa, xb)
    mid = a.n * b.n / 2.0
    better = "" if u == mid else (_label(a) if u < mid else _label(b))
    ma, mb = float(np.median(xa)), float(np.median(xb))
    detail = f"median {_fmt(ma)} vs {_fmt(mb)}"
    return TestResult(family, a.world, a.slip, _label(a), _label(b), f"{what} to converge", detail, u, p, 1.0, better)


def _fmt(x: float) -> str:
    return "not reached" if not np.isfinite(x) else f"{x:.0f}"


def _holm(tests: list[TestResult]) -> list[TestResult]:
    adjusted = holm([t.p for t in tests])
    return [TestResult(**{**asdict(t), "p_holm": q}) for t, q in zip(tests, adjusted)]


@dataclass
class Verdicts:
    """Per (world, slip) verdict strings for H1-H3, and Q4 per algorithm."""

    h1: dict[tuple[str, float], str]
    h2: dict[tuple[str, float], str]
    h3: dict[tuple[str, float], str]
    q4: dict[str, str]


def _h1(res: StudyResult) -> tuple[list[TestResult], dict]:
    cfg = res.config
    small = [a for a in cfg.alphas if a <= H1_SMALL_MAX]
    large = [a for a in cfg.alphas if a > H1_SMALL_MAX]
    tests: list[TestResult] = []
    parts: dict[tuple[str, float], tuple[bool, SeedOutcomes | None]] = {}
    if "qrl" not in cfg.algorithms or not small or not large:
        return [], {}
    for w in cfg.worlds:
        for p in cfg.slips:
            outs = {a: res.outcomes[("qrl", w, p, a)] for a in cfg.alphas}
            conv = {a: int((o.converged > 0).sum()) for a, o in outs.items()}
            ref = min(small, key=lambda a: (-conv[a], a))
            parts[(w, p)] = (all(conv[a] >= H1_SMALL_FRACTION * cfg.seeds for a in small), outs[ref])
            tests += [_fisher("H1", outs[a], outs[ref], "converged") for a in large]
    tests = _holm(tests)
    verdicts = {}
    for (w, p), (part_a, _ref) in parts.items():
        drops = [t for t in tests if (t.world, t.slip) == (w, p) and t.significant and t.better == t.b]
        first = min((float(t.a.split("@")[1]) for t in drops), default=None)
        small_txt = "every alpha <= 0.1 converges >= 90%" if part_a else "some alpha <= 0.1 converges < 90%"
        if part_a and first is not None and first <= 0.2 + 1e-12:
            verdicts[(w, p)] = f"holds ({small_txt}; significantly fewer converge from alpha {first:g})"
        elif first is not None:
            verdicts[(w, p)] = f"direction only ({small_txt}; first significant drop at alpha {first:g})"
        else:
            verdicts[(w, p)] = f"fails ({small_txt}; no significant drop at any alpha > 0.1)"
    return tests, verdicts


def _against_classical(res: StudyResult, family: str, make) -> list[TestResult]:
    cfg = res.config
    tests = []
    rivals = [c for c in CLASSICAL if c in cfg.algorithms]
    if "qrl" not in cfg.algorithms:
        return []
    for w in cfg.worlds:
        for p in cfg.slips:
            q = res.outcomes[_key(res, "qrl", w, p)]
            tests += [make(family, q, res.outcomes[_key(res, c, w, p)]) for c in rivals]
    return _holm(tests)


def _key(res: StudyResult, alg: str, world: str, slip: float) -> tuple[str, str, float, float]:
    return (alg, world, slip, res.best(alg, world, slip).alpha)


def _side_verdict(tests: list[TestResult], w: str, p: float, claim: str) -> str:
    mine = [t for t in tests if (t.world, t.slip) == (w, p)]
    wins = [t.b.split("@")[0] for t in mine if t.significant and t.better == t.a]
    losses = [t.b.split("@")[0] for t in mine if t.significant and t.better == t.b]
    if losses:
        return f"contradicted: {', '.join(losses)} significantly {claim}" + (
            f"; qrl better than {', '.join(wins)}" if wins else ""
        )
    if mine and len(wins) == len(mine):
        return f"supported: qrl significantly {claim} than every classical rule"
    if wins:
        return f"partly: qrl significantly {claim} than {', '.join(wins)} only"
    return "not supported: no significant difference"


def _pairs(res: StudyResult) -> list[TestResult]:
    cfg = res.config
    tests = []
    for w in cfg.worlds:
        for p in cfg.slips:
            best = {a: res.outcomes[_key(res, a, w, p)] for a in cfg.algorithms}
            for a, b in combinations(cfg.algorithms, 2):
                tests.append(_fisher("pairs", best[a], best[b], "converged"))
                tests.append(_rank("pairs", best[a], best[b], "moves"))
    return _holm(tests)


def _coop_label(c: CoopOutcomes) -> str:
    return f"{c.algorithm} x{c.fleet}"


def _q4(res: StudyResult) -> tuple[list[TestResult], dict[str, str]]:
    tests = []
    for c in res.coop:
        solo = next((s for s in res.coop if s.algorithm == c.algorithm and s.fleet == 1), None)
        if solo is None or c.fleet == 1:
            continue
        for what, xa, xb in (
            ("episodes per qubot", c.converged, solo.converged),
            ("fleet moves", c.fleet_moves, solo.fleet_moves),
        ):
            u, p = mann_whitney_u(censored(xa, c.converged), censored(xb, solo.converged))
            mid = len(c.seeds) * len(solo.seeds) / 2.0
            better = "" if u == mid else (_coop_label(c) if u < mid else _coop_label(solo))
            ma, mb = np.median(censored(xa, c.converged)), np.median(censored(xb, solo.converged))
            detail = f"median {_fmt(ma)} vs {_fmt(mb)}"
            tests.append(
                TestResult("Q4", c.world, 0.0, _coop_label(c), _coop_label(solo), what, detail, u, p, 1.0, better)
            )
    tests = _holm(tests)
    verdicts = {}
    for alg in dict.fromkeys(c.algorithm for c in res.coop):
        mine = [t for t in tests if t.a.startswith(alg + " x")]
        faster = [
            t.a.split(" x")[1] for t in mine if t.measure == "episodes per qubot" and t.significant and t.better == t.a
        ]
        cheaper = [t.a.split(" x")[1] for t in mine if t.measure == "fleet moves" and t.significant and t.better == t.a]
        costlier = [
            t.a.split(" x")[1] for t in mine if t.measure == "fleet moves" and t.significant and t.better == t.b
        ]
        slower = [
            t.a.split(" x")[1] for t in mine if t.measure == "episodes per qubot" and t.significant and t.better == t.b
        ]
        parts = [
            f"fewer episodes per qubot with {', '.join(faster)} qubots"
            if faster
            else "no fleet size needs significantly fewer episodes per qubot",
            f"fewer fleet moves with {', '.join(cheaper)}" if cheaper else "",
            f"more fleet moves with {', '.join(costlier)}" if costlier else "",
            f"more episodes per qubot with {', '.join(slower)}" if slower else "",
        ]
        verdicts[alg] = "; ".join(x for x in parts if x)
    return tests, verdicts


def run_tests(res: StudyResult) -> tuple[list[TestResult], Verdicts]:
    """Every family of the plan, Holm within each; and the verdicts."""
    h1, v1 = _h1(res)
    h2 = _against_classical(res, "H2", lambda f, a, b: _rank(f, a, b, "moves"))
    h2e = _against_classical(res, "H2-episodes", lambda f, a, b: _rank(f, a, b, "episodes"))
    h3 = _against_classical(res, "H3", lambda f, a, b: _fisher(f, a, b, "lockin"))
    pairs = _pairs(res)
    q4, v4 = _q4(res)
    cells = [(w, p) for w in res.config.worlds for p in res.config.slips] if "qrl" in res.config.algorithms else []
    verdicts = Verdicts(
        h1=v1,
        h2={c: _side_verdict(h2, *c, "faster (fewer moves)") for c in cells},
        h3={c: _side_verdict(h3, *c, "fewer lock-ins") for c in cells},
        q4=v4,
    )
    return h1 + h2 + h2e + h3 + pairs + q4, verdicts


def early_stop_check(res: StudyResult) -> list[dict]:
    """Seed by seed: the study's (early-stopped) call against the run to the horizon.

    The rerun holds the seeds that converged; the others ran to the horizon in the
    study already (early stop only stops converged seeds), so they cannot differ.
    """
    rows = []
    for full in res.check:
        early = res.outcomes.get(full.key)
        if early is None:
            continue
        mine = {int(s): int(c) for s, c in zip(early.seeds, early.converged)}
        later = {int(s): int(c) for s, c in zip(full.seeds, full.converged)}
        differ = [s for s in later if later[s] != mine[s]]
        rows.append(
            {
                "algorithm": full.algorithm,
                "world": full.world,
                "slip": full.slip,
                "alpha": full.alpha,
                "seeds": early.n,
                "converged_early_stop": sum(c > 0 for c in mine.values()),
                "converged_full_horizon": sum(c > 0 for s, c in mine.items() if s not in later)
                + sum(c > 0 for c in later.values()),
                "seeds_rerun": sorted(later),
                "seeds_that_differ": differ,
                "episodes_differ": {str(s): [mine[s], later[s]] for s in differ},
            }
        )
    return rows


def early_stop_pilot(res: StudyResult) -> list[dict]:
    """Per rule: the pilot's seed runs whose first W-episode optimal streak was not the
    final one (early stop would have called them converged too early), and what the
    study then did (early stop only where there were none)."""
    rows = []
    for alg in res.config.algorithms:
        runs = [o for o in res.pilot if o.algorithm == alg]
        if not runs:
            continue
        differ = []
        for o in runs:
            for seed, early, full in zip(o.seeds, o.first_streak, o.converged):  # type: ignore[arg-type]
                if int(early) != int(full):
                    differ.append(
                        {
                            "slip": o.slip,
                            "alpha": o.alpha,
                            "hyper": o.hyper,
                            "seed": int(seed),
                            "early_stop": int(early),
                            "full_horizon": int(full),
                        }
                    )
        rows.append(
            {
                "algorithm": alg,
                "seed_runs": sum(o.n for o in runs),
                "differ": len(differ),
                "early_stop": res.early_stop.get(alg, True),
                "runs_that_differ": differ,
            }
        )
    return rows
