"""A CHSH test over many Bell pairs from a real qnet process: `experiment chsh`.

Two holders, alice and bob, each with their own random-number stream, get N pairs from
the qnet process and measure their halves at randomly chosen CHSH angles
(`quantum.protocols.CHSH_ANGLES`) through qnet's queryable, as two qubots would. S is
estimated from the outcomes (`quantum.protocols.chsh_estimate`); with depolarizing p the
expected value is 2 sqrt 2 (1 - p), computed by `chsh_exact` on the same Werner state.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.nodes.qnet_client import QnetClient
from qubot_fleet.ops.lab import local_mesh
from qubot_fleet.progress import Progress
from qubot_fleet.quantum.protocols import CHSH_ANGLES, bell_pair, chsh_estimate, chsh_exact

BATCH = 2000  # pairs asked of qnet per query


def measure(pairs: int, p: float, seed: int, progress: Progress | None = None) -> dict[str, Any]:
    """One CHSH run: a router and a qnet with depolarizing p, alice and bob measuring;
    progress(pairs measured, pairs) after each batch."""
    a, a2, b, b2 = CHSH_ANGLES
    rng_a = np.random.default_rng([seed, 1])
    rng_b = np.random.default_rng([seed, 2])
    t0 = time.monotonic()
    a_set: list[int] = []
    b_set: list[int] = []
    a_bits: list[int] = []
    b_bits: list[int] = []
    qnet_args = ["--depolarize", f"{p:.17g}", "--seed", str(seed)]
    with local_mesh(qnet_args=qnet_args) as (endpoint, _lab):
        opts = MeshOptions(mode="peer", connect=[endpoint])
        with open_session(opts) as sa, open_session(opts) as sb:
            alice = QnetClient(sa, "default", "alice")
            bob = QnetClient(sb, "default", "bob")
            for done in range(0, pairs, BATCH):
                n = min(BATCH, pairs - done)
                mine, theirs = alice.pairs("bob", n)
                xs = rng_a.integers(2, size=n).tolist()
                ys = rng_b.integers(2, size=n).tolist()
                a_bits += alice.measure(mine, angles=[a2 if x else a for x in xs])
                b_bits += bob.measure(theirs, angles=[b2 if y else b for y in ys])
                a_set += xs
                b_set += ys
                if progress is not None:
                    progress(done + n, pairs)
    est = chsh_estimate(a_set, b_set, a_bits, b_bits)
    return {
        "s": est.s,
        "sigma": est.sigma,
        "correlations": list(est.correlations),
        "counts": list(est.counts),
        "pairs": pairs,
        "depolarize": p,
        "seed": seed,
        "expected": chsh_exact(bell_pair(p)),
        "formula": 2 * math.sqrt(2) * (1 - p),
        "seconds": round(time.monotonic() - t0, 2),
    }


def summary_line(r: dict[str, Any]) -> str:
    return (
        f"chsh: S = {r['s']:.4f} +- {r['sigma']:.4f} (1 sigma) over {r['pairs']} pairs, "
        f"depolarize {r['depolarize']:g}; expected 2 sqrt 2 (1 - p) = {r['formula']:.4f}; classical bound 2"
    )


def plot(path: str | Path, results: list[dict[str, Any]]) -> None:
    """S against p with 2 sqrt 2 (1 - p) and the classical bound (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = [r["depolarize"] for r in results]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    grid = [i / 100 for i in range(101)]
    ax.plot(grid, [2 * math.sqrt(2) * (1 - x) for x in grid], "-", label="2 sqrt 2 (1 - p)")
    ax.axhline(2.0, color="grey", linestyle="--", label="classical bound 2")
    ax.errorbar(ps, [r["s"] for r in results], yerr=[r["sigma"] for r in results], fmt="o", label="measured S")
    ax.set_xlabel("depolarizing p")
    ax.set_ylabel("CHSH S")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
