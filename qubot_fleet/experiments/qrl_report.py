"""The QRL study's outputs: markdown tables (what the command prints and docs quote),
the summary JSON (one object per configuration with every measure and interval), a CSV
of the same, and the plots; ``run_and_report`` is the one call the command makes.

Why the outputs are checked before the run: the paper-study preset takes half an hour;
a name that already exists (no file a user made is overwritten) must fail at once.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.experiments.coop_study import CoopOutcomes
from qubot_fleet.experiments.errors import BadValue
from qubot_fleet.experiments.qrl_config import StudyConfig
from qubot_fleet.experiments.qrl_hypotheses import (
    TestResult,
    Verdicts,
    early_stop_check,
    early_stop_pilot,
    run_tests,
)
from qubot_fleet.experiments.qrl_measures import censored
from qubot_fleet.experiments.qrl_plots import plot_study
from qubot_fleet.experiments.qrl_study import StudyResult, run_study
from qubot_fleet.learning.base import DEFAULT_HYPER
from qubot_fleet.progress import Progress
from qubot_fleet.stats import bootstrap_ci, wilson
from qubot_fleet.world.catalog import resolve_world
from qubot_fleet.world.dynamics import slip_value_iteration

__all__ = ["StudyOutputs", "coop_summary", "markdown_report", "run_and_report", "slip_optimal_routes", "summary_json"]


@dataclass(frozen=True)
class StudyOutputs:
    summary_json: str | None = None
    csv: str | None = None
    plot: str | None = None  # also <stem>-moves.png and <stem>-coop.png beside it

    def paths(self) -> list[Path]:
        out = [Path(p) for p in (self.summary_json, self.csv) if p]
        if self.plot:
            p = Path(self.plot)
            out += [p, p.with_name(f"{p.stem}-moves{p.suffix}"), p.with_name(f"{p.stem}-coop{p.suffix}")]
        return out


def _num(x: float | None, digits: int = 0) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _ci(block: dict, key: str = "median", ci: str = "ci") -> str:
    m, (lo, hi) = block[key], block[ci]
    if m is None:
        return "not reached" + (f" [{_num(lo)}, -]" if lo is not None else "")
    return f"{_num(m)} [{_num(lo)}, {'beyond' if hi is None else _num(hi)}]"


def slip_optimal_routes(cfg: StudyConfig) -> list[dict]:
    """Per world and slip: the slip MDP's optimal route length against the shortest route."""
    rows = []
    gamma = DEFAULT_HYPER["qrl"]["gamma"]  # the learners' discount, so "optimal" is what they aim at
    for name in cfg.worlds:
        w = resolve_world(name)
        s, g = w.index(w.start), w.index(w.goal)
        for p in cfg.slips:
            V, policy = slip_value_iteration(
                w.transitions, w.moved, g, p, (cfg.rewards.goal, cfg.rewards.step, cfg.rewards.blocked), gamma
            )
            length, cur, seen = 0, s, set()
            while cur != g and cur not in seen:
                seen.add(cur)
                cur = int(w.transitions[cur, policy[cur]])
                length += 1
            rows.append(
                {
                    "world": name,
                    "slip": p,
                    "shortest": w.optimal_moves(),
                    "slip_optimal_route": length if cur == g else None,
                    "V_start": float(V[s]),
                }
            )
    return rows


def coop_summary(c: CoopOutcomes, resamples: int) -> dict:
    k = int((c.converged > 0).sum())
    n = len(c.seeds)

    def block(values: np.ndarray) -> dict:
        x = censored(values, c.converged)
        lo, hi = bootstrap_ci(x, resamples=resamples)
        med = float(np.median(x))
        return {"median": med if np.isfinite(med) else None, "ci": [lo, hi if np.isfinite(hi) else None]}

    return {
        "algorithm": c.algorithm,
        "world": c.world,
        "alpha": c.alpha,
        "hyper": c.hyper,
        "qubots": c.fleet,
        "seeds": n,
        "converged": k,
        "converged_ci": list(wilson(k, n)),
        "episodes_per_qubot": block(c.converged),
        "fleet_episodes": block(c.converged * c.fleet),
        "moves_per_qubot": block(c.moves_per_qubot),
        "fleet_moves": block(c.fleet_moves),
    }


def platform_info() -> dict[str, Any]:
    """What a bit-for-bit rerun must match besides the code: numpy's version and the SIMD
    kernel it dispatches for the trigonometry the Grover rules use. qrl-grover-aa on a
    slippery floor is chaotic in the last bit: one ulp more in arcsin moves a cell's
    converged count by several seeds (docs/learning.md), and numpy picks an AVX-512 arcsin
    only on CPUs that have it."""
    import platform

    kernels: dict[str, str] = {}
    try:
        from numpy.lib.introspect import opt_func_info

        for name, sigs in opt_func_info(func_name="^(arcsin|sin|cos)$", signature="float64.*").items():
            kernels[name] = next(iter(sigs.values()))["current"]
    except (ImportError, StopIteration, KeyError, TypeError):
        pass
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "kernels": kernels,
    }


def summary_json(res: StudyResult, tests: list[TestResult], verdicts: Verdicts) -> dict:
    cfg = res.config
    best = {
        (b.algorithm, b.world, b.slip, b.alpha)
        for b in (res.best(a, w, p) for a in cfg.algorithms for w in cfg.worlds for p in cfg.slips)
    }
    configs = []
    for s in res.summaries:
        configs.append({**s.to_json(), "best_alpha": (s.algorithm, s.world, s.slip, s.alpha) in best})
    cfg_json = {k: v for k, v in asdict(cfg).items()}
    return {
        "study": cfg_json,
        "elapsed_s": round(res.elapsed_s, 1),
        "cpu_s": round(res.cpu_s, 1),
        "job_cpu_s": [{"job": label, "cpu_s": cpu} for label, cpu in res.job_cpu],
        "jobs": res.jobs,
        "load_before": list(res.load_before),
        "load_after": list(res.load_after),
        "platform": platform_info(),
        "chosen_exploration": res.chosen,
        "tuning": [t.to_json() for t in res.tuning],
        "configurations": configs,
        "tests": [t.to_json() for t in tests],
        "verdicts": {
            "H1": {f"{w} slip {p:g}": v for (w, p), v in verdicts.h1.items()},
            "H2": {f"{w} slip {p:g}": v for (w, p), v in verdicts.h2.items()},
            "H3": {f"{w} slip {p:g}": v for (w, p), v in verdicts.h3.items()},
            "Q4": verdicts.q4,
        },
        "early_stop_pilot": early_stop_pilot(res),
        "early_stop_check": early_stop_check(res),
        "slip_optimal": slip_optimal_routes(cfg),
        "cooperative": [coop_summary(c, cfg.resamples) for c in res.coop],
    }


_CSV_FIELDS = [
    "algorithm", "world", "slip", "alpha", "hyper", "seeds", "converged", "converged_lo", "converged_hi",
    "episodes_median", "episodes_lo", "episodes_hi", "episodes_median_converged",
    "moves_median", "moves_lo", "moves_hi", "moves_median_converged",
    "lockins", "lockin_lo", "lockin_hi", "behaviour_end", "behaviour_lo", "behaviour_hi",
    "stopped_on_episodes", "stopped_on_moves", "best_alpha",
]  # fmt: skip


def _csv_row(c: dict) -> list:
    e, m = c["episodes_to_converge"], c["moves_to_converge"]
    return [
        c["algorithm"], c["world"], c["slip"], c["alpha"], ";".join(f"{k}={v:g}" for k, v in c["hyper"].items()),
        c["seeds"], c["converged"], *c["converged_ci"], e["median"], *e["ci"], e["median_converged"],
        m["median"], *m["ci"], m["median_converged"], c["lockins"], *c["lockin_ci"],
        c["behaviour_end"], *c["behaviour_end_ci"], c["stopped_on_episodes"], c["stopped_on_moves"], c["best_alpha"],
    ]  # fmt: skip


def markdown_report(res: StudyResult, tests: list[TestResult], verdicts: Verdicts, doc: dict) -> str:
    cfg = res.config
    out = [
        f"QRL study: {len(cfg.algorithms)} algorithms x {len(cfg.worlds)} worlds x {len(cfg.slips)} slips x "
        f"{len(cfg.alphas)} alphas, {cfg.seeds} seeds; horizon {cfg.episodes} episodes, {cfg.max_steps} moves per "
        f"episode, {cfg.max_moves or 'no'} moves per seed; window {cfg.window}; {res.elapsed_s:.0f} s with "
        f"{res.jobs} job(s) ({res.cpu_s:.0f} s of CPU in the jobs), load {res.load_before[0]:.2f} before, "
        f"{res.load_after[0]:.2f} after",
        "",
        f"Tuned exploration ({cfg.tuning_world}, slip 0, jointly with the alpha grid, "
        f"seeds {cfg.tuning_seed0}-{cfg.tuning_seed0 + cfg.seeds - 1}): "
        + "; ".join(f"{a} {p}={v:g}" for a, d in res.chosen.items() for p, v in d.items()),
        "",
    ]
    for w in cfg.worlds:
        out += [f"### {w}: each algorithm at its best alpha", ""]
        out += [
            "| algorithm | slip | alpha | converged [95% CI] | moves to converge [CI] | episodes [CI] | lock-ins | behaviour at end |"
        ]
        out += ["|---|---|---|---|---|---|---|---|"]
        for p in cfg.slips:
            for a in cfg.algorithms:
                s = res.best(a, w, p)
                lo, hi = s.converged_ci
                out.append(
                    f"| {a} | {p:g} | {s.alpha:g} | {s.converged}/{s.seeds} [{lo:.2f}, {hi:.2f}] | "
                    f"{_ci(s.moves_to_converge)} | {_ci(s.episodes_to_converge)} | {s.lockins}/{s.seeds} | "
                    f"{_num(s.behaviour_end, 1)} |"
                )
        out.append("")
    out += _grid_tables(res)
    for fam, title in (("H1", "H1: qrl, each large alpha against its best small alpha (Fisher, converged)"),
                       ("H2", "H2: qrl against each classical rule, best alphas (Mann-Whitney, moves)"),
                       ("H2-episodes", "H2, secondary: the same on episodes"),
                       ("H3", "H3: qrl against each classical rule, best alphas (Fisher, lock-ins)"),
                       ("Q4", "Q4: fleets against one qubot (Mann-Whitney)")):  # fmt: skip
        fam_tests = [t for t in tests if t.family == fam]
        if not fam_tests:
            continue
        out += [f"### {title}; Holm over {len(fam_tests)} tests", ""]
        out += [
            "| world | slip | a | b | measure | a vs b | p | Holm p | favours |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for t in fam_tests:
            mark = "**" if t.significant else ""
            out.append(
                f"| {t.world} | {t.slip:g} | {t.a} | {t.b} | {t.measure} | {t.detail} | {t.p:.3g} | "
                f"{mark}{t.p_holm:.3g}{mark} | {t.better or '-'} |"
            )
        out.append("")
    pairs = [t for t in tests if t.family == "pairs"]
    out += [
        f"All pairs at best alphas (exploratory): {sum(t.significant for t in pairs)} of {len(pairs)} significant after Holm.",
        "",
    ]
    out += ["### Verdicts", ""]
    for name, table in (("H1", verdicts.h1), ("H2", verdicts.h2), ("H3", verdicts.h3)):
        for (w, p), v in table.items():
            out.append(f"- {name} {w} slip {p:g}: {v}")
    for a, v in verdicts.q4.items():
        out.append(f"- Q4 {a}: {v}")
    out.append("")
    if doc["cooperative"]:
        out += [
            "### Cooperative fleets",
            "",
            "| algorithm | alpha | qubots | converged | episodes per qubot [CI] | fleet episodes [CI] | moves per qubot [CI] | fleet moves [CI] |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in doc["cooperative"]:
            out.append(
                f"| {c['algorithm']} | {c['alpha']:g} | {c['qubots']} | {c['converged']}/{c['seeds']} | "
                + " | ".join(
                    _ci(c[k]) for k in ("episodes_per_qubot", "fleet_episodes", "moves_per_qubot", "fleet_moves")
                )
                + " |"
            )
        out.append("")
    for p in doc["early_stop_pilot"]:
        out.append(
            f"Early-stop pilot, {p['algorithm']}: {p['differ']} of {p['seed_runs']} full-horizon seed runs would "
            + (
                "differ: every seed of its tuning and study ran to the horizon."
                if p["differ"]
                else "differ: early stop kept."
            )
        )
    if doc["early_stop_pilot"]:
        out.append("")
    checks = doc["early_stop_check"]
    if checks:
        differ = sum(len(c["seeds_that_differ"]) for c in checks)
        n = sum(cfg.seeds for _ in checks)
        out += [
            f"Early stop against the full horizon: {differ} of {n} seed runs differ ({len(checks)} configurations).",
            "",
        ]
    bad = [r for r in doc["slip_optimal"] if r["slip_optimal_route"] != r["shortest"]]
    out += [
        "Slip MDP check: the optimal policy's route is the shortest one on every world and slip"
        if not bad
        else "Slip MDP check: the optimal policy's route is longer than the shortest on "
        + ", ".join(f"{r['world']} slip {r['slip']:g}" for r in bad),
    ]
    return "\n".join(out)


def _grid_tables(res: StudyResult) -> list[str]:
    """Converged and lock-in counts over the alpha grid, per world and slip."""
    cfg = res.config
    out = []
    by_key = {(s.algorithm, s.world, s.slip, s.alpha): s for s in res.summaries}
    for w in cfg.worlds:
        for p in cfg.slips:
            out += [f"#### {w}, slip {p:g}: converged / lock-ins (of {cfg.seeds}) per alpha", ""]
            out += [
                "| algorithm | " + " | ".join(f"{a:g}" for a in cfg.alphas) + " |",
                "|---|" + "---|" * len(cfg.alphas),
            ]
            for a in cfg.algorithms:
                cells = [by_key[(a, w, p, x)] for x in cfg.alphas]
                out.append(f"| {a} | " + " | ".join(f"{c.converged}/{c.lockins}" for c in cells) + " |")
            out.append("")
    return out


def run_and_report(
    cfg: StudyConfig, outputs: StudyOutputs, jobs: int = 1, progress: Progress | None = None
) -> list[str]:
    """Check the outputs, run the study, test, write the files; returns the lines to print."""
    cfg.check()
    for p in outputs.paths():
        if p.exists():
            raise ValueError(f"{p} exists; the study never overwrites a file (choose another name)")
        if not p.parent.is_dir():
            raise ValueError(f"{p}: no directory {p.parent}")
    if outputs.plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise BadValue("plot", "needs matplotlib: pip install 'qubot-fleet[plot]'") from None
    if jobs < 1 or jobs > (os.cpu_count() or 1) * 4:
        raise BadValue("jobs", f"must be between 1 and {(os.cpu_count() or 1) * 4}, got {jobs}")
    res = run_study(cfg, jobs, progress)
    tests, verdicts = run_tests(res)
    doc = summary_json(res, tests, verdicts)
    lines = [markdown_report(res, tests, verdicts, doc)]
    if outputs.summary_json:
        Path(outputs.summary_json).write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        lines.append(f"summary json: {outputs.summary_json}")
    if outputs.csv:
        with open(outputs.csv, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(_CSV_FIELDS)
            for c in doc["configurations"]:
                w.writerow(_csv_row(c))
        lines.append(f"csv: {outputs.csv}")
    if outputs.plot:
        lines.append("plots: " + ", ".join(plot_study(res, doc, outputs.plot)))
    return lines
