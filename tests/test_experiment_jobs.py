"""The job runner: results in submission order, the costliest job first, progress through
one callback, and a SIGTERM that stops its spawned workers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from qubot_fleet.experiments.jobs import JobRunner

# The workers are spawned, so the job function must live in a module they can import.
HELPER = textwrap.dedent(
    """
    import os
    import time

    def square(job, report):
        n, pause = job
        for i in range(n):
            time.sleep(pause)
            report(i + 1, n)
        return (n * n, os.getpid(), time.monotonic())
    """
)


@pytest.fixture
def helper(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    (tmp_path / "jobs_helper.py").write_text(HELPER)
    monkeypatch.syspath_prepend(str(tmp_path))
    import jobs_helper  # type: ignore[import-not-found]

    return jobs_helper


def test_inline_runs_the_costliest_first_and_returns_in_submission_order(helper) -> None:  # type: ignore[no-untyped-def]
    seen: list[tuple[int, int]] = []
    jobs = [(1, 0.0), (4, 0.0), (2, 0.0)]
    with JobRunner(helper.square, 1, lambda i, done: seen.append((i, done))) as run:
        out = run.batch(jobs, cost=lambda job: job[0])
    assert [r[0] for r in out] == [1, 16, 4]  # submission order
    started = sorted(range(3), key=lambda i: out[i][2])
    assert started == [1, 2, 0]  # finished (so ran) costliest first
    assert seen[:4] == [(1, 1), (1, 2), (1, 3), (1, 4)] and seen[-1] == (0, 1)
    assert {pid for _, pid, _ in out} == {os.getpid()}


def test_two_workers_report_progress_and_keep_the_order(helper) -> None:  # type: ignore[no-untyped-def]
    seen: dict[int, int] = {}
    jobs = [(3, 0.05), (6, 0.05), (2, 0.05), (5, 0.05)]
    with JobRunner(helper.square, 2, lambda i, done: seen.__setitem__(i, max(done, seen.get(i, 0)))) as run:
        out = run.batch(jobs, cost=lambda job: job[0])
        again = run.batch([(1, 0.0)], cost=lambda job: 1.0)  # the pool serves batch after batch
    assert [r[0] for r in out] == [9, 36, 4, 25] and again[0][0] == 1
    assert len({pid for _, pid, _ in out} - {os.getpid()}) == 2  # two worker processes, not this one
    assert seen == {0: 3, 1: 6, 2: 2, 3: 5}  # every job's last report (done == total) arrived
    with pytest.raises(ValueError, match="workers must be >= 1"):
        JobRunner(helper.square, 0)


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (OSError, IndexError, ValueError):
                continue
    return out


def test_sigterm_stops_the_workers(tmp_path: Path) -> None:
    """A parent killed by SIGTERM mid-batch exits 143 and leaves no worker computing."""
    (tmp_path / "jobs_helper.py").write_text(HELPER)
    script = textwrap.dedent(
        """
        import jobs_helper
        from qubot_fleet.experiments.jobs import JobRunner

        if __name__ == "__main__":
            with JobRunner(jobs_helper.square, 2) as run:
                run.batch([(600, 0.1)] * 4, cost=lambda job: 1.0)
        """
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            workers = [c for c in _children(proc.pid) if "spawn_main" in open(f"/proc/{c}/cmdline").read()]
            time.sleep(0.2)
        assert len(workers) >= 2, "the pool never started"
        time.sleep(1.0)  # the jobs are running
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(os.path.exists(f"/proc/{w}") for w in workers):
            time.sleep(0.1)
        alive = [
            w for w in workers if os.path.exists(f"/proc/{w}") and open(f"/proc/{w}/stat").read().split()[2] != "Z"
        ]
        assert not alive, f"workers still running after SIGTERM: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
