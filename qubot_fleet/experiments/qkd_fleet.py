"""BB84 between two real qubot processes over a real qnet: the `--fleet` runs of
`experiment qkd`, and the lines and rows their table prints.

Why apart from `experiments.qkd`: that module runs the post-processing in process at the
block sizes the bound is about; this one starts a throw-away mesh (`ops.lab`) and runs
real `qkd` tasks as the fleet does, reading each run's typed result (`tasks.results`).
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qubot_fleet.progress import Progress
from qubot_fleet.tasks.results import BadResult, QkdResult, parse_result

__all__ = ["RUN_HEADERS", "Link", "head_line", "qber_line", "run_qkd", "run_rows", "summarize"]

RUN_HEADERS = ("run", "arrived", "sifted", "sample", "QBER", "leaked", "final", "key", "aborted")
RUN_TIMEOUT_S = 180.0


@dataclass(frozen=True)
class Link:
    """qnet's channel between the two qubots."""

    eavesdrop: bool = False
    depolarize: float = 0.0
    loss: float = 0.0
    seed: int = 1

    def qnet_args(self) -> list[str]:
        args = ["--seed", str(self.seed), "--depolarize", str(self.depolarize), "--loss", str(self.loss)]
        return args + (["--eavesdrop", "q01,q02"] if self.eavesdrop else [])


def run_qkd(
    bits: int,
    runs: int,
    link: Link,
    params: dict[str, Any] | None = None,
    progress: Progress | None = None,
) -> list[QkdResult]:
    """`runs` qkd tasks from q01 to q02 over a qnet on `link`, the two qubot processes
    sharing a fresh pre-shared secret; each task's result (an aborted or failed run too,
    with its reason)."""
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.ops.lab import TaskRunner, comms_specs, local_mesh, write_qkd_secrets

    results = []
    with contextlib.ExitStack() as stack:
        run_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="qf-qkd-")))
        secret = write_qkd_secrets(run_dir / "qkd-secrets.json", ["q01", "q02"])
        extra = comms_specs("lab", ["q01", "q02"], qkd_secret=secret)
        endpoint, _ = stack.enter_context(local_mesh("lab", link.qnet_args(), extra=extra, run_dir=run_dir))
        session = stack.enter_context(open_session(MeshOptions(mode="peer", connect=[endpoint])))
        runner = TaskRunner(session, "lab")
        for i in range(runs):
            ev = runner.run("q01", "qkd", {"peer": "q02", "bits": bits, **(params or {})}, timeout=RUN_TIMEOUT_S)
            results.append(run_result(ev.event, ev.result, ev.error))
            if progress is not None:
                progress(i + 1, runs)
        runner.close()
    return results


def run_result(event: str, result: dict[str, Any] | None, error: str | None) -> QkdResult:
    """One run's result; a failed run, or one whose result fails its model, as an abort
    with its reason (the run is counted, never dropped)."""
    try:
        parsed = parse_result("qkd", dict(result or {}))
    except BadResult as exc:
        return QkdResult(aborted=True, reason=error or str(exc), final_length=0, key_length=0)
    assert isinstance(parsed, QkdResult)
    if event != "completed":
        return parsed.model_copy(
            update={"aborted": True, "reason": error or parsed.reason, "final_length": 0, "key_length": 0}
        )
    return parsed


def summarize(bits: int, link: Link, results: list[QkdResult]) -> dict[str, Any]:
    measured = [(r.qber, r.sample_size) for r in results if r.qber is not None and r.sample_size]
    n_sample = sum(n for _, n in measured)
    mean = sum(q * n for q, n in measured) / n_sample if n_sample else math.nan
    return {
        "bits": bits,
        "runs": len(results),
        "eavesdrop": link.eavesdrop,
        "depolarize": link.depolarize,
        "loss": link.loss,
        "qber_mean": mean,  # pooled over the samples
        "qber_sigma": math.sqrt(max(mean * (1 - mean), 1e-12) / n_sample) if n_sample else math.nan,
        "qber_tolerance": next((r.qber_tolerance for r in results if r.qber_tolerance is not None), math.nan),
        "sample": n_sample,
        "aborted": sum(r.aborted for r in results),
        "final_length_mean": sum(r.final_length for r in results) / max(len(results), 1),
    }


def run_rows(results: list[QkdResult]) -> list[list[str]]:
    """A row per run under RUN_HEADERS, then how it was authenticated or why it aborted."""
    rows = []
    for i, r in enumerate(results, 1):
        how = f"aborted: {r.reason}" if r.aborted else f"authenticated by {r.auth_segment}"
        rows.append(
            [
                str(i),
                str(r.arrived or 0),
                str(r.sifted_length or 0),
                str(r.sample_size or 0),
                "-" if r.qber is None else f"{r.qber:.4f}",
                "-" if r.leaked_bits is None else str(r.leaked_bits),
                str(r.final_length),
                str(r.key_length),
                str(r.aborted),
                how,
            ]
        )
    return rows


def head_line(summary: dict[str, Any]) -> str:
    return (
        f"BB84 q01 -> q02, {summary['bits']} qubits, eavesdropper {'on' if summary['eavesdrop'] else 'off'}, "
        f"depolarize {summary['depolarize']:g}, loss {summary['loss']:g}"
    )


def qber_line(summary: dict[str, Any]) -> str:
    return (
        f"QBER {summary['qber_mean']:.4f} +- {summary['qber_sigma']:.4f} (1 sigma, pooled sample of "
        f"{summary['sample']}); tolerance fixed in advance {summary['qber_tolerance']:g}; "
        f"{summary['aborted']}/{summary['runs']} aborted"
    )
