"""Run a batch of independent jobs on N worker processes: the longest first, progress
through one callback, the results in submission order.

Why a module of its own: a study is a plan (which jobs, what each phase needs from the
one before); how jobs reach the cores is a separate job, the same for every plan.  Why
spawned workers: the parent may have opened sessions or threads, which a forked child
would inherit half-alive.  Why the longest first: with a few jobs of very different
cost, starting the costliest ones early keeps both cores busy to the end of a batch.

``workers=1`` runs every job in this process (the same results: a job never reads
another job's state).  A SIGTERM to the parent (from the main thread's handler this
module installs when none is set) ends the batch with SystemExit, and the pool is
terminated on the way out, so no worker keeps computing for a dead parent.
"""

from __future__ import annotations

import queue as queue_mod
import signal
import threading
import time
from collections.abc import Callable, Sequence
from functools import partial
from multiprocessing import get_context
from multiprocessing.pool import AsyncResult, Pool
from types import TracebackType
from typing import Any, Generic, TypeVar

from qubot_fleet.progress import Progress

__all__ = ["JobRunner", "Report"]

J = TypeVar("J")
R = TypeVar("R")
Report = Progress  # a job's report(done, total): units of that job done so far
_REPORT_EVERY = 0.5  # seconds between a worker's progress messages


def _in_worker(fn: Callable[[Any, Report], Any], job: Any, index: int, progress_queue: Any) -> Any:
    """One job in a worker; its progress goes to the parent at most twice a second."""
    last = [0.0]

    def report(done: int | None = None, total: int | None = None, *, text: str | None = None) -> None:
        now = time.monotonic()
        if done is not None and (done == total or now - last[0] > _REPORT_EVERY):
            last[0] = now
            progress_queue.put((index, done))

    return fn(job, report)


class JobRunner(Generic[J, R]):
    """``with JobRunner(fn, workers, on_progress) as run: results = run.batch(jobs, cost)``.

    fn(job, report) -> result must be a module-level function (it is pickled to the
    workers); on_progress(index, done) gets the index of the job in its batch and the
    units it has done.
    """

    def __init__(
        self, fn: Callable[[J, Report], R], workers: int, on_progress: Callable[[int, int], None] | None = None
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.fn = fn
        self.workers = workers
        self.on_progress = on_progress
        self._pool: Pool | None = None
        self._manager: Any = None
        self._queue: Any = None

    def __enter__(self) -> JobRunner[J, R]:
        if self.workers > 1:
            _terminate_as_exit()
            ctx = get_context("spawn")
            self._manager = ctx.Manager()
            self._queue = self._manager.Queue()
            self._pool = ctx.Pool(processes=self.workers)
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if self._pool is not None:
            if kind is None:
                self._pool.close()
            else:  # interrupted: stop the workers now, not after their jobs
                self._pool.terminate()
            self._pool.join()
            self._manager.shutdown()
            self._pool = self._manager = self._queue = None

    def batch(self, jobs: Sequence[J], cost: Callable[[J], float]) -> list[R]:
        """Run every job (the costliest first); their results in the order of ``jobs``."""
        order = sorted(range(len(jobs)), key=lambda i: -cost(jobs[i]))  # stable: ties in given order
        if self._pool is None:
            out: dict[int, R] = {}
            for i in order:
                out[i] = self.fn(jobs[i], partial(self._report, i))
            return [out[i] for i in range(len(jobs))]
        pending: dict[int, AsyncResult] = {
            i: self._pool.apply_async(_in_worker, (self.fn, jobs[i], i, self._queue)) for i in order
        }
        while not all(r.ready() for r in pending.values()):
            next(iter(r for r in pending.values() if not r.ready())).wait(_REPORT_EVERY)
            self._drain()
        self._drain()
        return [pending[i].get() for i in range(len(jobs))]

    def _drain(self) -> None:
        try:
            while True:
                self._progress(*self._queue.get_nowait())
        except queue_mod.Empty:
            pass

    def _report(
        self, index: int, done: int | None = None, total: int | None = None, *, text: str | None = None
    ) -> None:
        if done is not None:
            self._progress(index, done)

    def _progress(self, index: int, done: int) -> None:
        if self.on_progress is not None:
            self.on_progress(index, done)


def _terminate_as_exit() -> None:
    """SIGTERM becomes SystemExit in the main thread, so the pool's workers are stopped
    on the way out (the default action would leave them computing for a dead parent)."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:

        def stop(signum: int, frame: object) -> None:
            raise SystemExit(128 + signum)

        signal.signal(signal.SIGTERM, stop)
