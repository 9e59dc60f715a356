"""Do qubots that share their tables learn faster? `experiment cooperative`.

For each fleet size N and each seed, N learner processes (`nodes.coop_worker`) learn the
same world on a throw-away mesh and share their value tables and amplitudes every
`sync_every` episodes; a run ends when the shared greedy policy is optimal (or after
`max_episodes`). Reported: episodes per qubot until then, and in total, per fleet size
over the seeds.
"""

from __future__ import annotations

import json
import queue
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import decode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.nodes.coop_worker import WorkerConfig
from qubot_fleet.ops.lab import local_mesh
from qubot_fleet.ops.launcher import Fleet, ProcessSpec
from qubot_fleet.progress import Progress, status_line

COORDINATOR = "coord"  # the name the workers report to
RUN_DEADLINE_S = 600.0  # one (size, seed) run at most
SUMMARY_HEADERS = ("qubots", "runs", "optimal", "episodes/qubot (mean)", "total (mean)", "per seed")


@dataclass(frozen=True)
class Setup:
    """What every learner of the study shares."""

    world: str
    algorithm: str
    alpha: float
    sync_every: int
    max_episodes: int


def worker_spec(setup: Setup, worker: str, peers: list[str], fleet: str, seed: int, endpoint: str) -> ProcessSpec:
    """One learner process: `experiment cooperative --worker CONFIG` (`nodes.coop_worker`),
    its WorkerConfig passed whole as JSON."""
    cfg = WorkerConfig(
        worker,
        peers,
        COORDINATOR,
        fleet,
        setup.world,
        setup.algorithm,
        setup.alpha,
        seed,
        setup.sync_every,
        setup.max_episodes,
    )
    args = ["experiment", "cooperative", "--worker", json.dumps(asdict(cfg)), "-e", endpoint]
    return ProcessSpec(worker, args, ready=f"coop {worker} ready")


def run_size(
    session: Any, endpoint: str, setup: Setup, n: int, seed: int, run_dir: Path, say: Callable[[str], None]
) -> dict[str, Any]:
    """N workers on their own fleet name; wait for the round whose shared policy is optimal."""
    fleet = f"coop-{n}-s{seed}"
    ids = [f"w{i + 1}" for i in range(n)]
    reports: queue.Queue[bytes] = queue.Queue()
    sub = session.declare_subscriber(
        Keys(fleet).qcomm_into(COORDINATOR, "coop.report"), lambda s: reports.put(bytes(s.payload.to_bytes()))
    )
    specs = [
        worker_spec(setup, w, [x for x in ids if x != w], fleet, seed * 1000 + i, endpoint) for i, w in enumerate(ids)
    ]
    t0 = time.monotonic()
    seen: dict[str, dict[str, Any]] = {}
    with Fleet(specs, run_dir / fleet, restart="never", grace=3.0) as workers:
        workers.start_all_then_wait(ids)
        t1 = time.monotonic()
        deadline = time.monotonic() + RUN_DEADLINE_S
        while len(seen) < n and time.monotonic() < deadline:
            try:
                msg = decode(reports.get(timeout=1.0), m.QcommMessage)
            except queue.Empty:
                if not workers.running():
                    break
                continue
            rep = msg.body
            say(
                f"{n} qubots, seed {seed}: round {rep['round']}, "
                f"{rep['episodes']} episodes each, greedy {rep['greedy_length']}/{rep['optimum']}"
            )
            if rep["optimal"] or rep["episodes"] >= setup.max_episodes:
                seen[msg.sender] = rep
    sub.undeclare()
    final: dict[str, Any] = max(seen.values(), key=lambda r: r["episodes"]) if seen else {}
    return {
        "qubots": n,
        "seed": seed,
        "optimal": bool(seen) and all(r["optimal"] for r in seen.values()),
        "episodes_per_qubot": final.get("episodes"),
        "total_episodes": (final.get("episodes") or 0) * n,
        "greedy_length": final.get("greedy_length"),
        "optimum": final.get("optimum"),
        "learning_seconds": round(time.monotonic() - t1, 2),
        "seconds": round(time.monotonic() - t0, 2),
    }


def run_study(
    sizes: list[int], seeds: list[int], setup: Setup, progress: Progress | None = None
) -> list[dict[str, Any]]:
    """Every (size, seed) run on one throw-away mesh; progress(text=...) at each report."""
    say = status_line(progress)
    results = []
    with (
        tempfile.TemporaryDirectory(prefix="qf-coop-") as tmp,
        local_mesh(qnet_args=None, run_dir=Path(tmp)) as (endpoint, _),
        open_session(MeshOptions(mode="peer", connect=[endpoint])) as session,
    ):
        for n in sizes:
            for seed in seeds:
                results.append(run_size(session, endpoint, setup, n, seed, Path(tmp), say))
    return results


def summarize(sizes: list[int], results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per fleet size over the seeds: all optimal?, episodes per qubot and in total."""
    summary = []
    for n in sizes:
        rows = [r for r in results if r["qubots"] == n]
        eps = [r["episodes_per_qubot"] or 0 for r in rows]
        summary.append(
            {
                "qubots": n,
                "runs": len(rows),
                "all_optimal": all(r["optimal"] for r in rows),
                "episodes_per_qubot": eps,
                "episodes_per_qubot_mean": sum(eps) / len(eps),
                "total_episodes_mean": sum(e * n for e in eps) / len(eps),
            }
        )
    return summary


def summary_rows(summary: list[dict[str, Any]]) -> list[list[str]]:
    """A row per fleet size under SUMMARY_HEADERS."""
    return [
        [
            str(s["qubots"]),
            str(s["runs"]),
            str(s["all_optimal"]),
            f"{s['episodes_per_qubot_mean']:.1f}",
            f"{s['total_episodes_mean']:.1f}",
            str(s["episodes_per_qubot"]),
        ]
        for s in summary
    ]


def plot(path: str | Path, summary: list[dict[str, Any]]) -> None:
    """Episodes per qubot and in total against fleet size (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    xs = [s["qubots"] for s in summary]
    ax.plot(xs, [s["episodes_per_qubot_mean"] for s in summary], "o-", label="episodes per qubot")
    ax.plot(xs, [s["total_episodes_mean"] for s in summary], "s--", label="episodes in total")
    ax.set_xlabel("qubots sharing tables")
    ax.set_ylabel("episodes until the shared policy is optimal")
    ax.set_xticks(xs)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
