"""The QRL study's figures: Fig. 4 as the study sees it (converged and lock-in fractions
against alpha, a panel per world and slip), the median moves to converge, and the
cooperative fleets.  Needs matplotlib (the plot extra); imported only to draw.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.experiments.qrl_study import StudyResult

__all__ = ["plot_study"]


def _or_nan(x: float | None) -> float:
    return np.nan if x is None else float(x)


def plot_study(res: StudyResult, doc: dict, path: str, dpi: int = 80) -> list[str]:
    """Fig. 4 as the study sees it: converged (solid, Wilson CI) and lock-in (dashed)
    fractions against alpha, a panel per world (columns) and slip (rows); beside it
    the median moves to converge, and the cooperative fleets.  Returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = res.config
    by_key = {(s.algorithm, s.world, s.slip, s.alpha): s for s in res.summaries}
    colours = {a: f"C{i}" for i, a in enumerate(cfg.algorithms)}
    files = []
    for kind in ("converged", "moves"):
        fig, axes = plt.subplots(
            len(cfg.slips),
            len(cfg.worlds),
            figsize=(4.2 * len(cfg.worlds), 3.3 * len(cfg.slips)),
            squeeze=False,
            sharex=True,
        )
        for i, p in enumerate(cfg.slips):
            for j, w in enumerate(cfg.worlds):
                ax = axes[i][j]
                for a in cfg.algorithms:
                    cells = [by_key[(a, w, p, x)] for x in cfg.alphas]
                    x = np.array(cfg.alphas)
                    style: dict[str, Any] = dict(color=colours[a], marker="o", ms=3, lw=1.2, capsize=2, label=a)
                    if kind == "converged":
                        f = np.array([c.converged / c.seeds for c in cells])
                        lo = np.array([c.converged_ci[0] for c in cells])
                        hi = np.array([c.converged_ci[1] for c in cells])
                        ax.errorbar(x, f, yerr=np.maximum(0, [f - lo, hi - f]), **style)
                        ax.plot(x, [c.lockins / c.seeds for c in cells], color=colours[a], ls="--", lw=1.0)
                        ax.set_ylim(-0.03, 1.03)
                    else:
                        m = np.array([c.median_moves for c in cells])
                        ok = np.isfinite(m)
                        lo = np.array([_or_nan(c.moves_to_converge["ci"][0]) for c in cells])
                        hi = np.array([_or_nan(c.moves_to_converge["ci"][1]) for c in cells])
                        hi = np.where(np.isfinite(hi), hi, m)
                        if ok.any():
                            ax.errorbar(x[ok], m[ok], yerr=np.maximum(0, [m[ok] - lo[ok], hi[ok] - m[ok]]), **style)
                        ax.set_yscale("log")
                ax.set_xscale("log")
                ax.set_title(f"{w}, slip {p:g}", fontsize=9)
                if i == len(cfg.slips) - 1:
                    ax.set_xlabel("alpha")
        axes[0][0].set_ylabel(
            "converged (solid, 95% CI) / lock-in (dashed)"
            if kind == "converged"
            else "median moves to converge (95% CI)"
        )
        axes[0][-1].legend(fontsize=7, loc="best")
        fig.suptitle(
            f"QRL study, {cfg.seeds} seeds per point"
            + ("" if kind == "converged" else " (missing: median not reached)")
        )
        fig.tight_layout()
        target = (
            Path(path) if kind == "converged" else Path(path).with_name(f"{Path(path).stem}-moves{Path(path).suffix}")
        )
        fig.savefig(target, dpi=dpi)
        plt.close(fig)
        files.append(str(target))
    if doc["cooperative"]:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), squeeze=False)
        for a in dict.fromkeys(c["algorithm"] for c in doc["cooperative"]):
            rows = [c for c in doc["cooperative"] if c["algorithm"] == a]
            for ax, key in zip(axes[0], ("episodes_per_qubot", "fleet_moves")):
                pts = [(c["qubots"], c[key]["median"], c[key]["ci"]) for c in rows if c[key]["median"] is not None]
                if pts:
                    sizes, meds, cis = (list(v) for v in zip(*pts))
                    below = [mm - (c[0] if c[0] is not None else mm) for mm, c in zip(meds, cis)]
                    above = [(c[1] if c[1] is not None else mm) - mm for mm, c in zip(meds, cis)]
                    ax.errorbar(sizes, meds, yerr=np.maximum(0, [below, above]), marker="o", capsize=3, label=a)
                ax.set_xscale("log", base=2)
                ax.set_xlabel("qubots in the fleet")
                ax.set_ylabel(key.replace("_", " ") + " to converge (median, 95% CI)")
        axes[0][0].legend(fontsize=8)
        fig.tight_layout()
        target = Path(path).with_name(f"{Path(path).stem}-coop{Path(path).suffix}")
        fig.savefig(target, dpi=dpi)
        plt.close(fig)
        files.append(str(target))
    return files
