"""The figure of `experiment joint-search`: queries against group size, and success under noise."""

from __future__ import annotations

import numpy as np

from qubot_fleet.experiments.joint_search import JointReport

__all__ = ["plot_joint_search"]


def plot_joint_search(report: JointReport, path: str, dpi: int = 90) -> None:
    """Two panels: oracle queries (and N - 1) against 5^k; found-the-minimum rate per noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a_q, a_s) = plt.subplots(1, 2, figsize=(13, 5))
    keys = sorted({(r.map, r.noise) for r in report.rows})
    for key in keys:
        rs = sorted((r for r in report.rows if (r.map, r.noise) == key), key=lambda r: r.k)
        n = np.array([r.moves for r in rs], dtype=float)
        label = f"{key[0]}, {key[1]}"
        a_q.plot(n, [r.queries_mean for r in rs], marker="o", label=f"Durr-Hoyer: {label}")
        a_q.plot(
            n, [max(r.last_mean, 1.0) for r in rs], marker=".", linestyle=":", label=f"to last improvement: {label}"
        )
        p = np.array([r.found / r.decisions for r in rs])
        a_s.errorbar(
            [r.k for r in rs],
            p,
            yerr=[p - [r.found_lo for r in rs], [r.found_hi for r in rs] - p],
            marker="o",
            capsize=3,
            label=label,
        )
    ks = sorted({r.k for r in report.rows})
    n_all = np.array([5.0**k for k in ks])
    a_q.plot(n_all, n_all - 1, color="black", linewidth=2, label="classical scan N - 1")
    a_q.axvline(741, color="grey", linestyle="--", linewidth=1, label="budget crossover N = 741")
    a_q.set_xscale("log")
    a_q.set_yscale("log")
    a_q.set_xlabel("joint moves N = 5^k")
    a_q.set_ylabel("queries per decision")
    a_q.set_title("one joint-move decision: quantum vs classical")
    a_q.legend(fontsize=7)
    a_s.set_xlabel("group size k")
    a_s.set_ylabel("true minimum found (Wilson 95%)")
    a_s.set_ylim(-0.02, 1.02)
    a_s.set_xticks(ks)
    a_s.set_title("success per decision, by noise model")
    a_s.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
