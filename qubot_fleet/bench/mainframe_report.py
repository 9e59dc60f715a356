"""What `bench mainframe` prints: a row per fleet size and the lines under the table.

Apart from the run (`bench.mainframe`) so the measuring and the wording change apart.
"""

from __future__ import annotations

from qubot_fleet.bench.mainframe import GOAL_P99_MS, SizeRun
from qubot_fleet.bench.measure import percentile

__all__ = ["HEADERS", "lines", "rows"]

HEADERS = (
    "stand-ins",
    "states/s recorded",
    "x bare sub",
    "sent",
    "recorded",
    "lost",
    "window missing",
    "record lag p99 ms",
    "mainframe cores",
    "per 1k states/s",
    "router cores",
    "generators cores",
    "assigned p50 ms",
    "p99 ms",
    "p99 x echo",
    "tasks",
    "USS/qubot kB",
)


def rows(runs: list[SizeRun]) -> list[list[object]]:
    out: list[list[object]] = []
    for r in runs:
        echo99 = percentile(r.echo_ms, 99)
        out.append(
            [
                r.qubots,
                r.state_rate,
                r.state_rate / r.bare_rate if r.bare_rate > 0 else float("nan"),
                r.sent,
                r.recorded,
                r.lost,
                r.window_missing,
                percentile(r.lag_ms, 99),
                r.mainframe_cpu,
                r.cpu_per_kstates(r.mainframe_cpu),
                r.router_cpu,
                r.generators_cpu,
                r.p(50),
                r.p(99),
                r.p(99) / echo99 if echo99 > 0 else float("nan"),
                ", ".join(f"{k} {v}" for k, v in sorted(r.states.items())),
                r.uss_per_qubot / 1024,
            ]
        )
    return out


def lines(runs: list[SizeRun], task_rate: float) -> list[str]:
    out = []
    for r in runs:
        out.append(
            f"{r.qubots} stand-ins on {r.generators} generators: alive at the mainframe {r.start_s:.1f} s after start; "
            f"{r.submitted} tasks at {task_rate:g}/s over {r.seconds:.1f} s ({r.submit_retries} submits retried, "
            f"{r.submit_failed} never answered); "
            f"yardsticks: bare subscriber {r.bare_rate:.0f} states/s, echo p50 {percentile(r.echo_ms, 50):.2f} ms "
            f"p99 {percentile(r.echo_ms, 99):.2f} ms; mainframe USS {r.mainframe_uss0 / 2**20:.1f} -> "
            f"{r.mainframe_uss / 2**20:.1f} MB ({(r.mainframe_uss - r.mainframe_uss_w0) / 2**20:+.1f} MB in the window), "
            f"RSS {r.mainframe_rss / 2**20:.1f} MB; warm-up task assigned in {r.warmup_ms:.0f} ms"
            + (f"; {r.unreported} generator(s) gave no count" if r.unreported else "")
        )
    broken = next((r for r in runs if r.broken), None)
    goal = f"0 lost and submit -> assigned p99 < {GOAL_P99_MS:g} ms"
    if broken is None:
        out.append(f"goal ({goal}): met at every size measured, up to {max(r.qubots for r in runs)} stand-ins")
    else:
        why = []
        if broken.lost or broken.window_missing:
            why.append(f"{broken.lost} states lost ({broken.window_missing} inside the window)")
        if broken.assigned_ms and not broken.p(99) < GOAL_P99_MS:
            why.append(f"p99 {broken.p(99):.0f} ms")
        if len(broken.assigned_ms) < broken.submitted:
            why.append(f"{broken.submitted - len(broken.assigned_ms)} of {broken.submitted} tasks never assigned")
        out.append(f"goal ({goal}): breaks at {broken.qubots} stand-ins: {', '.join(why)}")
    return out
