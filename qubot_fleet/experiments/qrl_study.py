"""The QRL study (its plan in docs/learning.md): every algorithm on one alpha grid,
worlds, slips, tuned exploration, 20 seeds, early stop, then the cooperative fleets.

Why a scheduler and not a loop: the study is a few hundred configurations of very
different cost (a rule that never converges runs to the move budget), and the tuned
exploration value of an algorithm must be known before its study runs; so every
configuration is a ``Job`` (one numpy batch of alphas x seeds); an algorithm's pilot
(does early stop change its verdicts? run to the horizon on seeds used nowhere else) comes first, its tuning
as soon as the pilot is done, its study jobs as soon as its tuning is, the costly ones
first, and a
process pool (spawn context) keeps both cores busy.  ``jobs=1`` runs everything in
this process.  Progress is counted in seed-episodes (a seed that stops early counts
its remaining episodes as done).
"""

from __future__ import annotations

import heapq
import os
import queue as queue_mod
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

from qubot_fleet.experiments.coop_study import CoopJob, CoopOutcomes, run_coop_job
from qubot_fleet.experiments.qrl_config import EXPLORATION, StudyConfig
from qubot_fleet.experiments.qrl_measures import ConfigSummary, SeedOutcomes, outcomes_of, summarise_config
from qubot_fleet.learning.base import DEFAULT_HYPER, parse_algorithm
from qubot_fleet.learning.train import train_sweep
from qubot_fleet.progress import Progress
from qubot_fleet.world.catalog import resolve_world
from qubot_fleet.world.rewards import Rewards

__all__ = ["Job", "StudyResult", "best_cell", "early_stop_holds", "run_job", "run_study"]

# Relative CPU per unit of each rule's jobs (the second full run's study jobs), for
# starting the longest ready job first; and the phases in the order they gate others:
# a pilot gates its rule's tuning, a tuning its study, a study its fleets and checks.
_COST = {
    "qrl-grover-aa": 2.2,
    "sarsa": 1.5,
    "q-learning-softmax": 1.45,
    "sarsa-softmax": 1.4,
    "qrl-grover": 1.1,
    "qrl": 1.05,
}
_RANK = {"pilot": 0, "tune": 1, "cooperative": 2, "study": 2, "check": 3}


@dataclass(frozen=True)
class Job:
    """One numpy batch: an algorithm on a world at some slips x alphas x seeds."""

    phase: str  # "pilot" (early stop's validity), "tune", "study" or "check" (the no-early-stop rerun)
    algorithm: str
    world: str
    slips: tuple[float, ...]
    alphas: tuple[float, ...]
    seeds: tuple[int, ...]
    hyper: tuple[tuple[str, float | tuple[float, ...]], ...]  # a tuple value is swept in the batch
    episodes: int
    max_steps: int
    max_moves: int | None
    window: int
    tail: int
    rewards: Rewards
    stop_early: bool = True

    @property
    def units(self) -> int:
        values = max([len(v) for _, v in self.hyper if isinstance(v, tuple)], default=1)
        return values * len(self.slips) * len(self.alphas) * len(self.seeds) * self.episodes

    @property
    def label(self) -> str:
        return f"{self.phase} {self.algorithm} {self.world} slip {','.join(f'{p:g}' for p in self.slips)}"


def run_job(job: Job, progress: Progress | None = None) -> list[SeedOutcomes]:
    """Train the job's batch and reduce it to per-seed outcomes (what crosses processes)."""
    world = resolve_world(job.world)
    hyper: dict[str, Any] = dict(job.hyper)
    results = train_sweep(
        world,
        job.algorithm,
        job.episodes,
        job.alphas,
        job.seeds,
        rewards=job.rewards,
        max_steps=job.max_steps,
        progress=progress,
        slip=list(job.slips),
        window=job.window,
        max_moves=job.max_moves,
        stop_early=job.stop_early,
        **hyper,
    )
    return [outcomes_of(r, job.world, job.window, job.tail, job.max_moves) for r in results]


_SUMMARISED = ("tune", "study")  # the phases whose outcomes the report summarises per cell

Done = tuple[int, list[Any], list[ConfigSummary], float]  # key, outcomes, their summaries, CPU s


def _run_task(task: Job | CoopJob, key: int, resamples: int, report: Progress) -> Done:
    """One job where it runs: the training and, for tuning and study jobs, each cell's
    summary (its bootstrap intervals are most of the reduction's cost), so the parent
    only files results and the summaries run in parallel with the workers."""
    cpu = time.process_time()
    if isinstance(task, CoopJob):
        return key, list(run_coop_job(task, report)), [], time.process_time() - cpu
    outs = run_job(task, report)
    summaries = [summarise_config(o, resamples) for o in outs] if task.phase in _SUMMARISED else []
    return key, list(outs), summaries, time.process_time() - cpu


def _pool_task(task: Job | CoopJob, key: int, resamples: int, progress_queue: Any) -> Done:
    """Runs in a worker process; reports progress at most twice a second."""
    last = [0.0]

    def report(done: int | None = None, total: int | None = None, *, text: str | None = None) -> None:
        now = time.monotonic()
        if done is not None and (done == total or now - last[0] > 0.5):
            last[0] = now
            progress_queue.put((key, done))

    return _run_task(task, key, resamples, report)


def best_cell(cells: list[ConfigSummary], min_converged: int) -> ConfigSummary:
    """The plan's rule: fewest median moves among cells with >= min_converged seeds
    converged (ties: smaller alpha); otherwise most converged (ties: fewer median moves
    over the converged seeds, then smaller alpha)."""
    ok = [c for c in cells if c.converged >= min_converged]
    if ok:
        return min(ok, key=lambda c: (c.median_moves, c.alpha))
    return min(cells, key=lambda c: (-c.converged, c.median_moves_converged, c.alpha))


@dataclass
class StudyResult:
    """Everything the report, the tests of hypotheses and the JSON need."""

    config: StudyConfig
    tuning: list[ConfigSummary] = field(default_factory=list)
    chosen: dict[str, dict[str, float]] = field(default_factory=dict)
    summaries: list[ConfigSummary] = field(default_factory=list)
    outcomes: dict[tuple[str, str, float, float], SeedOutcomes] = field(default_factory=dict)
    check: list[SeedOutcomes] = field(default_factory=list)
    pilot: list[SeedOutcomes] = field(default_factory=list)
    early_stop: dict[str, bool] = field(default_factory=dict)  # per rule, from its pilot
    coop: list[CoopOutcomes] = field(default_factory=list)
    elapsed_s: float = 0.0
    cpu_s: float = 0.0  # summed over the jobs: the wall time on one quiet core
    job_cpu: list[tuple[str, float]] = field(default_factory=list)
    jobs: int = 1
    load_before: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_after: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def best(self, algorithm: str, world: str, slip: float) -> ConfigSummary:
        cells = [s for s in self.summaries if (s.algorithm, s.world, s.slip) == (algorithm, world, slip)]
        return best_cell(cells, self.config.min_converged)


class _Inline:
    """The executor interface for jobs=1: runs a task when it is submitted."""

    def __init__(self, on_progress: Callable[[int, int], None], resamples: int) -> None:
        self.on_progress = on_progress
        self.resamples = resamples

    def submit(self, task: Job | CoopJob, key: int) -> Future:
        fut: Future = Future()

        def report(done: int | None = None, total: int | None = None, *, text: str | None = None) -> None:
            if done is not None:
                self.on_progress(key, done)

        fut.set_result(_run_task(task, key, self.resamples, report))
        return fut


def _job(cfg: StudyConfig, phase: str, alg: str, world: str, slips, alphas, seeds, hyper, stop_early=True) -> Job:
    return Job(
        phase=phase,
        algorithm=alg,
        world=world,
        slips=tuple(slips),
        alphas=tuple(alphas),
        seeds=tuple(seeds),
        hyper=tuple(sorted(hyper.items())),
        episodes=cfg.episodes,
        max_steps=cfg.max_steps,
        max_moves=cfg.max_moves,
        window=cfg.window,
        tail=cfg.tail,
        rewards=cfg.rewards,
        stop_early=stop_early,
    )


def _default_value(alg: str) -> float:
    param, _ = EXPLORATION[alg]
    return DEFAULT_HYPER[parse_algorithm(alg)[0]][param]


def run_study(cfg: StudyConfig, jobs: int = 1, progress: Progress | None = None) -> StudyResult:
    """Run the study; progress(done, total, text=the label of the job that reported last)."""
    cfg.check()
    result = StudyResult(config=cfg, jobs=jobs, load_before=os.getloadavg())
    started = time.monotonic()
    seeds = tuple(range(cfg.seed0, cfg.seed0 + cfg.seeds))
    tuning_seeds = tuple(range(cfg.tuning_seed0, cfg.tuning_seed0 + cfg.seeds))
    done_units: dict[int, int] = {}
    tasks: dict[int, Job | CoopJob] = {}
    waiting_tune = {a: 1 if cfg.tune else 0 for a in cfg.algorithms}  # one job: all values as one batch
    coop_algs = [a for a in cfg.coop_algorithms if a in cfg.algorithms] if cfg.coop_sizes else []
    coop_needs = {a: cfg.coop_world in cfg.worlds and 0.0 in cfg.slips for a in coop_algs}
    total = 0  # planned units: every job known up front, submitted when ready
    for alg in cfg.algorithms:
        per = len(cfg.alphas) * cfg.seeds * cfg.episodes
        total += per * (len(cfg.exploration[alg]) if cfg.tune else 0)  # tuned jointly with the alpha grid
        total += per * len(cfg.worlds) * len(cfg.slips)
        total += _check_units(cfg)  # an upper bound: only converged seeds are rerun
        total += _pilot_units(cfg, alg)
        if coop_needs.get(alg):
            total += cfg.seeds * len(cfg.coop_sizes) * cfg.episodes

    def on_progress(key: int, done: int) -> None:
        done_units[key] = done
        if progress is not None:
            progress(sum(done_units.values()), total, text=tasks[key].label)

    pool = None
    if jobs > 1:
        _terminate_as_exit()
        manager = get_context("spawn").Manager()
        progress_queue = manager.Queue()
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))
        executor_submit = lambda task, key: pool.submit(_pool_task, task, key, cfg.resamples, progress_queue)  # noqa: E731
    else:
        inline = _Inline(on_progress, cfg.resamples)
        executor_submit = inline.submit
    pending: set[Future] = set()
    ready: list[tuple[int, float, int]] = []  # a heap of (phase rank, -cost, key)

    def submit(batch: list[Job | CoopJob]) -> None:
        """Jobs wait in `ready` and go to the pool only as a worker frees up, so a job that
        gates others (a pilot, a tuning) never queues behind study batches."""
        for task in batch:
            key = len(tasks)
            tasks[key] = task
            rank = _RANK[getattr(task, "phase", "cooperative")]
            heapq.heappush(ready, (rank, -_COST.get(task.algorithm, 1.0) * task.units, key))

    def dispatch() -> None:
        while ready and len(pending) < max(1, jobs):
            _, _, key = heapq.heappop(ready)
            pending.add(executor_submit(tasks[key], key))

    def submit_study(alg: str) -> None:
        hyper = result.chosen[alg]
        stop = result.early_stop[alg]
        submit([_job(cfg, "study", alg, w, cfg.slips, cfg.alphas, seeds, hyper, stop) for w in cfg.worlds])

    def submit_check(outs: list[SeedOutcomes]) -> None:
        """The full-horizon rerun of the seeds that converged (and so stopped early).

        Why only those: early stop only ever stops a converged seed, so a seed that did
        not converge ran to the horizon anyway, and seed k runs the same alone as in
        any batch; rerunning the converged seeds alone is the whole comparison.
        """
        batch: list[Job | CoopJob] = []
        for o in outs:
            if not result.early_stop[o.algorithm]:
                continue  # it ran every seed to the horizon: nothing to check
            if o.world == cfg.check_world and o.slip in cfg.check_slips and o.alpha in cfg.check_alphas:
                conv = tuple(int(x) for x, c in zip(o.seeds, o.converged) if c > 0)
                if conv:
                    batch.append(
                        _job(
                            cfg,
                            "check",
                            o.algorithm,
                            o.world,
                            (o.slip,),
                            (o.alpha,),
                            conv,
                            result.chosen[o.algorithm],
                            False,
                        )
                    )
        submit(batch)

    def submit_tuning(alg: str) -> None:
        param, _ = EXPLORATION[alg]
        if cfg.tune:
            values = tuple(cfg.exploration[alg])
            stop = result.early_stop[alg]
            submit([_job(cfg, "tune", alg, cfg.tuning_world, (0.0,), cfg.alphas, tuning_seeds, {param: values}, stop)])
        else:
            result.chosen[alg] = {param: _default_value(alg)}
            submit_study(alg)

    tune_cells: dict[str, list[ConfigSummary]] = {a: [] for a in cfg.algorithms}
    try:
        pilots = [_pilot_job(cfg, alg) for alg in cfg.algorithms] if cfg.pilot_seeds else []
        submit(list(pilots))
        if not pilots:
            for alg in cfg.algorithms:
                result.early_stop[alg] = True
                submit_tuning(alg)
        coop_waiting = {a for a in coop_algs if coop_needs[a]}
        dispatch()
        while pending:
            finished, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            if pool is not None:
                try:
                    while True:
                        on_progress(*progress_queue.get_nowait())
                except queue_mod.Empty:
                    pass
            for fut in finished:
                pending.discard(fut)
                key, outs, summaries, cpu = fut.result()
                task = tasks[key]
                result.cpu_s += cpu
                result.job_cpu.append((task.label, round(cpu, 1)))
                done_units[key] = task.units
                if isinstance(task, CoopJob):
                    result.coop.extend(outs)
                    continue
                if task.phase == "pilot":
                    result.pilot.extend(outs)
                    result.early_stop[task.algorithm] = early_stop_holds(outs)
                    submit_tuning(task.algorithm)
                elif task.phase == "tune":
                    tune_cells[task.algorithm] += summaries
                    waiting_tune[task.algorithm] -= 1
                    if waiting_tune[task.algorithm] == 0:
                        best = best_cell(tune_cells[task.algorithm], cfg.min_converged)
                        param, _ = EXPLORATION[task.algorithm]
                        result.chosen[task.algorithm] = {param: best.hyper[param]}
                        result.tuning += tune_cells[task.algorithm]
                        submit_study(task.algorithm)
                elif task.phase == "check":
                    result.check.extend(outs)
                else:
                    for o in outs:
                        result.outcomes[o.key] = o
                    result.summaries.extend(summaries)
                    submit_check(outs)
                    if task.algorithm in coop_waiting and task.world == cfg.coop_world:
                        best = result.best(task.algorithm, cfg.coop_world, 0.0)
                        submit([_coop_job(cfg, task.algorithm, best.alpha, result.chosen[task.algorithm])])
            dispatch()
    except BaseException:
        if pool is not None:  # interrupted: do not leave workers computing for a dead parent
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
        raise
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
            manager.shutdown()
    if progress is not None:  # the check's planned units were an upper bound
        progress(total, total, text="done")
    order = {a: i for i, a in enumerate(cfg.algorithms)}
    result.summaries.sort(key=lambda s: (cfg.worlds.index(s.world), s.slip, order[s.algorithm], s.alpha))
    result.tuning.sort(key=lambda s: (order[s.algorithm], sorted(s.hyper.items()), s.alpha))
    result.coop.sort(key=lambda c: (order[c.algorithm], c.fleet))
    result.elapsed_s = time.monotonic() - started
    result.load_after = os.getloadavg()
    return result


def _terminate_as_exit() -> None:
    """SIGTERM becomes SystemExit in the main thread, so the pool's workers are stopped
    on the way out (the default action would leave them computing for a dead parent)."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:

        def stop(signum: int, frame: object) -> None:
            raise SystemExit(128 + signum)

        signal.signal(signal.SIGTERM, stop)


def early_stop_holds(pilot: list[SeedOutcomes]) -> bool:
    """True when, in every pilot run, the first W-episode optimal streak (where early
    stop would end the seed) is also the final one (the full horizon's verdict)."""
    return all(o.first_streak is not None and bool((o.first_streak == o.converged).all()) for o in pilot)


def _pilot_cells(cfg: StudyConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return tuple(p for p in cfg.check_slips), tuple(a for a in cfg.check_alphas)


def _pilot_job(cfg: StudyConfig, alg: str) -> Job:
    """Full horizon, no early stop, every exploration value of the sweep: whichever the
    tuning picks, the pilot has covered it."""
    slips, alphas = _pilot_cells(cfg)
    seeds = range(cfg.pilot_seed0, cfg.pilot_seed0 + cfg.pilot_seeds)
    param, _ = EXPLORATION[alg]
    return _job(cfg, "pilot", alg, cfg.check_world, slips, alphas, seeds, {param: tuple(cfg.exploration[alg])}, False)


def _pilot_units(cfg: StudyConfig, alg: str) -> int:
    slips, alphas = _pilot_cells(cfg)
    return len(slips) * len(alphas) * len(cfg.exploration[alg]) * cfg.pilot_seeds * cfg.episodes


def _check_units(cfg: StudyConfig) -> int:
    alphas = [a for a in cfg.check_alphas if a in cfg.alphas]
    slips = [p for p in cfg.check_slips if p in cfg.slips]
    if cfg.check_world not in cfg.worlds:
        return 0
    return len(alphas) * len(slips) * cfg.seeds * cfg.episodes


def _coop_job(cfg: StudyConfig, alg: str, alpha: float, hyper: dict[str, float]) -> CoopJob:
    return CoopJob(
        algorithm=alg,
        world=cfg.coop_world,
        alpha=alpha,
        hyper=tuple(sorted(hyper.items())),
        fleets=tuple(cfg.coop_sizes),
        seeds=tuple(range(cfg.seed0, cfg.seed0 + cfg.seeds)),
        episodes=cfg.episodes,
        max_steps=cfg.max_steps,
        max_moves=cfg.max_moves,
        window=cfg.window,
        sync_every=cfg.sync_every,
        rewards=cfg.rewards,
    )
