"""What `bench mesh` prints: its runs side by side, then each run's lines.

Why apart from the run: the same figures are shown for one run or for a clean and a
shaped run of the same fleet, and the side-by-side table must name each figure once.
"""

from __future__ import annotations

import numpy as np

from qubot_fleet.bench.measure import percentile
from qubot_fleet.bench.mesh import MeshRun
from qubot_fleet.stats import bootstrap_ci


def lines(r: MeshRun) -> list[str]:
    states = ", ".join(f"{k} {v}" for k, v in sorted(r.states.items()))
    out = [
        f"{r.hosts} hosts x {r.qubots_per_host} qubots, links {r.links}: {r.tasks} tasks, "
        f"{r.concurrency} in flight ({states}) "
        f"in {r.seconds:.1f} s",
        "router CPU (cores): "
        + ", ".join(f"h{i} {c:.3f}" for i, c in enumerate(r.router_cpu))
        + f"; mainframe {r.mainframe_cpu:.3f}"
        + (f"; shapers {', '.join(f'{c:.3f}' for c in r.shaper_cpu)}" if r.shaper_cpu else ""),
        f"recorded QubotState: {r.recorded}; missing seqs while the mesh was whole (loss): {r.gaps}; "
        f"missing from the partition on (the cut host's, expected): {r.gaps_partition}",
    ]
    p = r.partition
    if p is not None:
        req = f"{min(p.requeued_s):.1f}-{max(p.requeued_s):.1f} s" if p.requeued_s else "none"
        out += [
            f"partition of host {p.host}: {len(p.held)} tasks held there at the cut; requeued {len(p.requeued_s)}"
            f" (after {req}); completed elsewhere {p.completed_elsewhere}; final states "
            + ", ".join(
                f"{s} {list(p.final_before_heal.values()).count(s)}" for s in sorted(set(p.final_before_heal.values()))
            ),
            f"after the heal: {p.changed_after_heal} of those records changed; mainframe rejected "
            f"{p.rejected_before} -> {p.rejected_after}",
        ]
    return out


def _ms(values: list[float]) -> tuple[str, str, str, str]:
    if not values:
        return ("0", "-", "-", "-")
    lo, hi = bootstrap_ci(values, statistic=np.median, seed=0)  # seeded: a run prints the same
    return (
        str(len(values)),
        f"{percentile(values, 50):,.0f} / {percentile(values, 99):,.0f}",
        f"{lo:,.0f} - {hi:,.0f}",
        f"{min(values):,.0f} / {max(values):,.0f}",
    )


def side_by_side(runs: list[MeshRun]) -> tuple[list[str], list[list[object]]]:
    """(headers, rows): one column per run (its links), one row per figure."""
    table: list[list[object]] = []

    def row(name: str, cells: list[object]) -> None:
        table.append([name, *cells])

    for name, pick in (("winner on host 0", lambda r: r.local_ms), ("winner on another host", lambda r: r.cross_ms)):
        cells = [_ms(pick(r)) for r in runs]
        row(f"submit -> assigned, {name}: n", [c[0] for c in cells])
        row("  p50 / p99 ms", [c[1] for c in cells])
        row("  p50 95% interval (bootstrap), ms", [c[2] for c in cells])
        row("  min / max ms", [c[3] for c in cells])
    row("tasks: final states", [", ".join(f"{k} {v}" for k, v in sorted(r.states.items())) for r in runs])
    row(
        "tasks: wall s (tasks/s)",
        [f"{r.seconds:.1f} ({sum(r.states.values()) / max(r.seconds, 1e-9):.1f})" for r in runs],
    )
    row("router CPU, cores (h0, h1, ...)", [" ".join(f"{c:.3f}" for c in r.router_cpu) for r in runs])
    row("shaper CPU, cores (h1, ...)", [" ".join(f"{c:.3f}" for c in r.shaper_cpu) or "-" for r in runs])
    row("mainframe CPU, cores", [f"{r.mainframe_cpu:.3f}" for r in runs])
    row("recorded QubotState", [f"{r.recorded:,}" for r in runs])
    row("  missing while whole (loss)", [r.gaps for r in runs])
    row("  missing from the cut on (expected)", [r.gaps_partition for r in runs])
    parts = [r.partition for r in runs]
    if any(p is not None for p in parts):
        row("partition: tasks held at the cut", [len(p.held) if p else "-" for p in parts])
        row("  requeued (s after the cut)", [_requeued(p.requeued_s) if p else "-" for p in parts])
        row("  completed elsewhere", [p.completed_elsewhere if p else "-" for p in parts])
        row("  records changed after the heal", [p.changed_after_heal if p else "-" for p in parts])
        row("  mainframe rejected, after", [str(p.rejected_after or "none") if p else "-" for p in parts])
    return ["measure", *(r.links for r in runs)], table


def _requeued(seconds: list[float]) -> str:
    return f"{len(seconds)} ({min(seconds):.1f}-{max(seconds):.1f})" if seconds else "0"
