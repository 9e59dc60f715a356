"""The patrol experiment's tables, verdict, CSV and figure (from a PatrolResult)."""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass
from typing import TextIO

import numpy as np

from qubot_fleet.experiments.patrol import DEFAULT_TILT_DEG, M90, SENSORS, PatrolResult

__all__ = ["Ratio", "Table", "header", "plot_patrol", "ratios", "roc_curve", "tables", "verdict", "write_csv"]


@dataclass(frozen=True)
class Ratio:
    depth_m: float
    tilt_deg: float
    ratio: float | None  # m_90(hall) / m_90(squid)
    lo: float | None
    hi: float | None


def ratios(result: PatrolResult) -> list[Ratio]:
    """m_90(Hall) / m_90(SQUID) per (depth, tilt), interval from the ends of the two intervals."""
    out = []
    for m in result.m90s:
        if m.sensor != "squid":
            continue
        h = result.m90(("hall"), m.depth_m, m.tilt_deg)
        ok = m.m90 and h.m90
        out.append(
            Ratio(
                m.depth_m,
                m.tilt_deg,
                h.m90 / m.m90 if ok else None,  # type: ignore[operator]
                h.lo / m.hi if h.lo and m.hi else None,
                h.hi / m.lo if h.hi and m.lo else None,
            )
        )
    return out


def roc_curve(clean_max: np.ndarray, local: np.ndarray, points: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """(P_fa, P_d) over one threshold swept on |z| (clean: max per site; planted: near the dipole)."""
    taus = np.geomspace(1.0, max(float(clean_max.max()), float(local.max()), 2.0) * 1.01, points)
    pfa = (clean_max[None, :] > taus[:, None]).mean(axis=1)
    pd = (local[None, :] > taus[:, None]).mean(axis=1)
    return pfa, pd


def _reached(m: M90) -> tuple[float, float, float] | None:
    """(m_90, low, high) with missing interval ends replaced by m_90; None if not reached."""
    if m.m90 is None:
        return None
    return m.m90, m.lo if m.lo is not None else m.m90, m.hi if m.hi is not None else m.m90


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _m90_text(m: M90) -> str:
    if m.m90 is None:
        return "> grid"
    return f"{_fmt(m.m90)} [{_fmt(m.lo)}, {_fmt(m.hi)}]"


Table = tuple[str, list[str], list[list[str]]]  # title, column headers, rows of cells


def header(result: PatrolResult) -> str:
    cfg = result.config
    return (
        f"patrol: {cfg.side}x{cfg.side} cells of 1 m, {cfg.seconds_per_cell:g} s per cell, nominal P_fa {cfg.false_alarm:g} "
        f"per survey, {cfg.sites} planted sites per point, seed {cfg.seed}; {result.seconds:.1f} s"
    )


def tables(result: PatrolResult) -> list[Table]:
    """The report's two tables as cells (the command lays them out)."""
    clean = [
        [
            c.sensor,
            f"{c.tilt_deg:g}",
            str(c.sites),
            str(c.alarms),
            f"{c.pfa:.2g} [{c.lo:.2g}, {c.hi:.2g}]",
            f"{c.sigma_t * 1e9:.3g}",
            f"{c.threshold:.3f}",
        ]
        for c in result.clean
    ]
    m90 = []
    for r in ratios(result):
        sq, ha = result.m90("squid", r.depth_m, r.tilt_deg), result.m90("hall", r.depth_m, r.tilt_deg)
        ratio = "-" if r.ratio is None else f"{r.ratio:.3g} [{_fmt(r.lo)}, {_fmt(r.hi)}]"
        gain = "-" if r.ratio is None else f"{r.ratio ** (1 / 3):.2f}x"
        m90.append([f"{r.depth_m:g}", f"{r.tilt_deg:g}", _m90_text(sq), _m90_text(ha), ratio, gain])
    return [
        (
            "clean sites: the measured P_fa at the survey's own threshold (Clopper-Pearson 95%)",
            ["sensor", "tilt deg", "sites", "alarms", "P_fa [95%]", "sigma nT", "k sigma"],
            clean,
        ),
        (
            f"smallest moment detected at P_d = {result.config.target_pd:g} (A m^2, interval from Wilson 95% bounds)",
            ["depth m", "tilt deg", "SQUID", "Hall", "Hall/SQUID", "depth gain"],
            m90,
        ),
    ]


def verdict(result: PatrolResult) -> str:
    main = [r for r in ratios(result) if r.tilt_deg == DEFAULT_TILT_DEG and r.ratio is not None]
    if not main:
        return "verdict: no m_90 reached on the grid for both sensors; widen the grid"
    holds = all(r.lo is not None and r.lo > 1 for r in main)
    span = f"{min(r.ratio for r in main):.3g}-{max(r.ratio for r in main):.3g}"  # type: ignore[type-var]
    sq = next(c for c in result.clean if c.sensor == "squid" and c.tilt_deg == DEFAULT_TILT_DEG)
    ha = next(c for c in result.clean if c.sensor == "hall" and c.tilt_deg == DEFAULT_TILT_DEG)
    return (
        f"verdict: the SQUID qubot {'detects' if holds else 'does NOT reliably detect'} smaller moments "
        f"(Hall/SQUID m_90 ratio {span} over the depths, {DEFAULT_TILT_DEG:g} deg tilt): it is the better "
        f"patroller by that factor in moment, its cube root in depth, not by the ~1e6 of the sensors' own "
        f"noise: the learned per-reading noise is {sq.sigma_t * 1e9:.3g} nT (SQUID, tilt-limited) against "
        f"{ha.sigma_t * 1e9:.3g} nT (Hall)."
    )


def write_csv(result: PatrolResult, fh: TextIO) -> None:
    rows = [asdict(p) for p in result.points]
    writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["sensor"])
    writer.writeheader()
    writer.writerows(rows)


def plot_patrol(result: PatrolResult, path: str) -> None:
    """P_d against moment, ROC at 1 m, m_90 against depth and against tilt: one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"squid": "tab:blue", "hall": "tab:red"}
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    ax = axes[0, 0]
    styles = ["-", "--", ":", "-."]
    for sensor in SENSORS:
        for d_i, depth in enumerate(result.config.depths_m):
            pts = [p for p in result.points if (p.sensor, p.depth_m, p.tilt_deg) == (sensor, depth, DEFAULT_TILT_DEG)]
            m = [p.moment_am2 for p in pts]
            pd = np.array([p.pd for p in pts])
            err = np.clip([[p.pd - p.lo for p in pts], [p.hi - p.pd for p in pts]], 0.0, None)  # rounding
            ax.errorbar(m, pd, yerr=err, color=colours[sensor], ls=styles[d_i % 4], marker=".", capsize=2,
                        label=f"{sensor} d={depth:g} m")  # fmt: skip
    ax.axhline(result.config.target_pd, color="grey", lw=0.8)
    ax.set(xscale="log", xlabel="dipole moment (A m^2)", ylabel="P_d (Wilson 95%)", title="detection at P_fa=1e-3")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for sensor in SENSORS:
        roc = result.roc.get(sensor, {})
        clean = roc.get("clean")
        at = _reached(result.m90(sensor, 1.0)) if any(m.depth_m == 1.0 for m in result.m90s) else None
        if clean is None or at is None:
            continue
        centre = at[0]
        keys = sorted((k for k in roc if k != "clean"), key=lambda k: abs(math.log(float(k) / centre)))[:3]
        for style, key in zip(("-", "--", ":"), sorted(keys, key=float)):
            pfa, pd = roc_curve(clean, roc[key])
            seen = pfa > 0  # below 1 / (clean sites) the clean sites cannot say
            label = f"{sensor} m={float(key):.3g} A m^2"
            ax.plot(pfa[seen], pd[seen], color=colours[sensor], ls=style, label=label)
    ax.axvline(result.config.false_alarm, color="grey", lw=0.8)
    ax.set(xscale="log", xlabel="P_fa per survey", ylabel="P_d", title="ROC at d = 1 m (clean sites' max |z|)")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    for sensor in SENSORS:
        rows = [(m.depth_m, _reached(m)) for m in result.m90s if m.sensor == sensor and m.tilt_deg == DEFAULT_TILT_DEG]
        reached = [(d, v) for d, v in rows if v is not None]
        if not reached:
            continue
        d = np.array([p[0] for p in reached])
        mid = np.array([p[1][0] for p in reached])
        err = np.clip([[p[1][0] - p[1][1] for p in reached], [p[1][2] - p[1][0] for p in reached]], 0.0, None)
        ax.errorbar(d, mid, yerr=err, color=colours[sensor], marker="o", capsize=3, label=sensor)
        dd = np.geomspace(d.min(), d.max(), 20)
        ref = min(1, len(d) - 1)
        ax.plot(dd, mid[ref] * (dd / d[ref]) ** 3, color=colours[sensor], lw=0.6, ls=":", label=f"{sensor} ~ d^3")
    ax.set(xscale="log", yscale="log", xlabel="depth (m)", ylabel="m_90 (A m^2)", title="smallest moment at P_d=0.9")
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for sensor in SENSORS:
        sweep = sorted((m.tilt_deg, _reached(m)) for m in result.m90s if m.sensor == sensor and m.depth_m == 1.0)
        tilt = [max(t, 1e-3) for t, v in sweep if v is not None]
        ax.plot(tilt, [v[0] for _, v in sweep if v is not None], color=colours[sensor], marker="o", label=sensor)
    ax.set(xscale="log", yscale="log", xlabel="tilt jitter (deg rms; 0 drawn at 1e-3)", ylabel="m_90 at d = 1 m (A m^2)",
           title="what the platform costs")  # fmt: skip
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
