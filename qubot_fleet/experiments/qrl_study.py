"""The QRL study (its plan in docs/learning.md): every algorithm on one alpha grid,
worlds, slips, tuned exploration, 20 seeds, early stop, then the cooperative fleets.

The plan is five phases, each one batch of ``Job``s (one numpy batch of alphas x seeds
each) on one ``JobRunner``: ``pilot`` (does early stop change a rule's verdicts? run
to the horizon on seeds used nowhere else), ``tune`` (each rule's exploration value),
``study``, ``check`` (the early-stopped seeds to the horizon), ``coop``.  Each phase
needs the one before it, and within a phase the runner starts the costliest jobs first
so both cores stay busy.  ``jobs=1`` runs everything in this process, with the same
results.  Progress is counted in seed-episodes (a seed that stops early counts its
remaining episodes as done).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

from qubot_fleet.experiments.coop_study import CoopJob, CoopOutcomes, run_coop_job
from qubot_fleet.experiments.jobs import JobRunner
from qubot_fleet.experiments.qrl_config import EXPLORATION, StudyConfig
from qubot_fleet.experiments.qrl_measures import ConfigSummary, SeedOutcomes, outcomes_of, summarise_config
from qubot_fleet.learning.base import DEFAULT_HYPER, parse_algorithm
from qubot_fleet.learning.train import train_sweep
from qubot_fleet.progress import Progress
from qubot_fleet.world.catalog import resolve_world
from qubot_fleet.world.rewards import Rewards

__all__ = ["Job", "StudyResult", "best_cell", "early_stop_holds", "run_job", "run_study"]

# Relative CPU per unit of each rule's jobs (the second full run's study jobs): the
# runner starts the costliest job of a phase first.
_COST = {
    "qrl-grover-aa": 2.2,
    "sarsa": 1.5,
    "q-learning-softmax": 1.45,
    "sarsa-softmax": 1.4,
    "qrl-grover": 1.1,
    "qrl": 1.05,
}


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

Done = tuple[list[Any], list[ConfigSummary], float]  # outcomes, their summaries, CPU s


def _run_task(task: Job | CoopJob, report: Progress, resamples: int) -> Done:
    """One job where it runs: the training and, for tuning and study jobs, each cell's
    summary (its bootstrap intervals are most of the reduction's cost), so the parent
    only files results and the summaries run in parallel with the workers."""
    cpu = time.process_time()
    if isinstance(task, CoopJob):
        return list(run_coop_job(task, report)), [], time.process_time() - cpu
    outs = run_job(task, report)
    summaries = [summarise_config(o, resamples) for o in outs] if task.phase in _SUMMARISED else []
    return list(outs), summaries, time.process_time() - cpu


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


def _cost(task: Job | CoopJob) -> float:
    return _COST.get(task.algorithm, 1.0) * task.units


class _Tally:
    """Progress in seed-episodes over the whole study: the batches run so far count in
    full (a seed that stopped early counted its remaining episodes as done)."""

    def __init__(self, total: int, progress: Progress | None) -> None:
        self.total, self.progress = total, progress
        self.finished = 0
        self.batch: Sequence[Job | CoopJob] = ()
        self.done: dict[int, int] = {}

    def start(self, batch: Sequence[Job | CoopJob]) -> None:
        self.batch, self.done = batch, {}

    def end(self) -> None:
        self.finished += sum(t.units for t in self.batch)
        self.batch, self.done = (), {}

    def __call__(self, index: int, done: int) -> None:
        self.done[index] = done
        if self.progress is not None:
            self.progress(self.finished + sum(self.done.values()), self.total, text=self.batch[index].label)


class _Plan:
    """The study's phases, each a batch on one runner: pilot (does early stop change a
    rule's verdicts?), tune (each rule's exploration value), study (every world x slip x
    alpha), check (the early-stopped seeds rerun to the horizon), coop (the fleets)."""

    def __init__(self, cfg: StudyConfig, result: StudyResult, runner: JobRunner, tally: _Tally) -> None:
        self.cfg, self.result, self.runner, self.tally = cfg, result, runner, tally
        self.seeds = tuple(range(cfg.seed0, cfg.seed0 + cfg.seeds))

    def _run(self, batch: Sequence[Job | CoopJob]) -> list[Done]:
        self.tally.start(batch)
        done = self.runner.batch(batch, _cost) if batch else []
        self.tally.end()
        for task, (_, _, cpu) in zip(batch, done):
            self.result.cpu_s += cpu
            self.result.job_cpu.append((task.label, round(cpu, 1)))
        return done

    def pilot(self) -> None:
        cfg, result = self.cfg, self.result
        algs = cfg.algorithms if cfg.pilot_seeds else ()
        for alg, (outs, _, _) in zip(algs, self._run([_pilot_job(cfg, alg) for alg in algs])):
            result.pilot.extend(outs)
            result.early_stop[alg] = early_stop_holds(outs)
        for alg in cfg.algorithms:
            result.early_stop.setdefault(alg, True)  # no pilot: early stop for every rule

    def tune(self) -> None:
        cfg, result = self.cfg, self.result
        if not cfg.tune:
            result.chosen = {alg: {EXPLORATION[alg][0]: _default_value(alg)} for alg in cfg.algorithms}
            return
        seeds = tuple(range(cfg.tuning_seed0, cfg.tuning_seed0 + cfg.seeds))
        batch = [
            _job(cfg, "tune", alg, cfg.tuning_world, (0.0,), cfg.alphas, seeds,
                 {EXPLORATION[alg][0]: tuple(cfg.exploration[alg])}, result.early_stop[alg])
            for alg in cfg.algorithms
        ]  # fmt: skip
        for alg, (_, cells, _) in zip(cfg.algorithms, self._run(batch)):
            param, _ = EXPLORATION[alg]
            result.chosen[alg] = {param: best_cell(cells, cfg.min_converged).hyper[param]}
            result.tuning += cells

    def study(self) -> None:
        cfg, result = self.cfg, self.result
        batch = [
            _job(cfg, "study", alg, w, cfg.slips, cfg.alphas, self.seeds, result.chosen[alg], result.early_stop[alg])
            for alg in cfg.algorithms
            for w in cfg.worlds
        ]
        for outs, cells, _ in self._run(batch):
            for o in outs:
                result.outcomes[o.key] = o
            result.summaries.extend(cells)

    def check(self) -> None:
        """The full-horizon rerun of the seeds that converged (and so stopped early).

        Why only those: early stop only ever stops a converged seed, so a seed that did
        not converge ran to the horizon anyway, and seed k runs the same alone as in
        any batch; rerunning the converged seeds alone is the whole comparison.
        """
        cfg, result = self.cfg, self.result
        batch: list[Job | CoopJob] = []
        for o in result.outcomes.values():
            if not result.early_stop[o.algorithm]:
                continue  # it ran every seed to the horizon: nothing to check
            if o.world == cfg.check_world and o.slip in cfg.check_slips and o.alpha in cfg.check_alphas:
                conv = tuple(int(x) for x, c in zip(o.seeds, o.converged) if c > 0)
                if conv:
                    hyper = result.chosen[o.algorithm]
                    batch.append(_job(cfg, "check", o.algorithm, o.world, (o.slip,), (o.alpha,), conv, hyper, False))
        for outs, _, _ in self._run(batch):
            result.check.extend(outs)

    def coop(self) -> None:
        cfg, result = self.cfg, self.result
        if cfg.coop_world not in cfg.worlds or 0.0 not in cfg.slips or not cfg.coop_sizes:
            return
        algs = [a for a in cfg.coop_algorithms if a in cfg.algorithms]
        batch = [_coop_job(cfg, a, result.best(a, cfg.coop_world, 0.0).alpha, result.chosen[a]) for a in algs]
        for outs, _, _ in self._run(batch):
            result.coop.extend(outs)


def _planned_units(cfg: StudyConfig) -> int:
    """Every job's units known up front (the check's an upper bound: only converged seeds
    are rerun)."""
    coop = cfg.coop_world in cfg.worlds and 0.0 in cfg.slips and bool(cfg.coop_sizes)
    total = 0
    for alg in cfg.algorithms:
        per = len(cfg.alphas) * cfg.seeds * cfg.episodes
        total += per * (len(cfg.exploration[alg]) if cfg.tune else 0)  # tuned jointly with the alpha grid
        total += per * len(cfg.worlds) * len(cfg.slips)
        total += _check_units(cfg)
        total += _pilot_units(cfg, alg)
        if coop and alg in cfg.coop_algorithms:
            total += cfg.seeds * len(cfg.coop_sizes) * cfg.episodes
    return total


def run_study(cfg: StudyConfig, jobs: int = 1, progress: Progress | None = None) -> StudyResult:
    """Run the study on ``jobs`` worker processes; progress(done, total, label of the job
    that reported last)."""
    cfg.check()
    result = StudyResult(config=cfg, jobs=jobs, load_before=os.getloadavg())
    started = time.monotonic()
    tally = _Tally(_planned_units(cfg), progress)
    with JobRunner(partial(_run_task, resamples=cfg.resamples), max(1, jobs), tally) as runner:
        plan = _Plan(cfg, result, runner, tally)
        plan.pilot()
        plan.tune()
        plan.study()
        plan.check()
        plan.coop()
    if progress is not None:  # the check's planned units were an upper bound
        progress(tally.total, tally.total, text="done")
    order = {a: i for i, a in enumerate(cfg.algorithms)}
    result.summaries.sort(key=lambda s: (cfg.worlds.index(s.world), s.slip, order[s.algorithm], s.alpha))
    result.tuning.sort(key=lambda s: (order[s.algorithm], sorted(s.hyper.items()), s.alpha))
    result.coop.sort(key=lambda c: (order[c.algorithm], c.fleet))
    result.check.sort(key=lambda o: (order[o.algorithm], cfg.worlds.index(o.world), o.slip, o.alpha))
    result.elapsed_s = time.monotonic() - started
    result.load_after = os.getloadavg()
    return result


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
