"""`learn`: run a learner on the qubot's world and keep what it learned.

The training (``qubot_fleet.learning.train.train``) runs on a thread the executor
owns, so ticks (and the state stream) go on while it works; ``tick`` polls it and
reports progress every tenth of the episodes.  Cancel stops it at the next episode.

The result carries the learning curve (moves per episode; averaged in buckets when
there are more than MAX_CURVE episodes, see ``curve_bucket``) and the greedy path
length.  For the QRL rules the learned action registers are stored in the memory QCU
and one rollout is made the paper's way: at each cell the stored register is moved
over the quantum bus into the decision QCU, the controller CNOTs it into the actuator
and the actuator's measurement picks the move (``policy_rollout_moves``; None if the
goal was not reached within the cap).  The values stay on the robot (``Qubot.learned``)
and a later ``navigate`` to the same goal uses them.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from qubot_fleet.learning.learners import DEFAULT_HYPER, parse_algorithm
from qubot_fleet.learning.train import TrainResult, train
from qubot_fleet.robot.mqcu import LearnedPolicy, Qubot
from qubot_fleet.robot.tasks.base import Decline, Estimate, Executor, Step, TaskContext
from qubot_fleet.robot.tasks.common import check_reachable
from qubot_fleet.tasks.params import LearnParams
from qubot_fleet.tasks.results import LearnResult
from qubot_fleet.world.grid import Cell

__all__ = ["EPISODES_PER_TICK_ESTIMATE", "MAX_CURVE", "Learn"]

EPISODES_PER_TICK_ESTIMATE = 10.0  # bid work: one tick-equivalent per 10 episodes (13x13 map, 10 Hz)
MAX_CURVE = 1000


class _Canceled(Exception):
    pass


def _ends(robot: Qubot, params: LearnParams) -> tuple[Cell, Cell]:
    """Start and goal on this qubot's map (its own when the task names none); ValueError
    when the map does not allow them."""
    world = robot.world
    start = world.start if params.start is None else params.start
    goal = world.goal if params.goal is None else params.goal
    if not world.is_free(start):
        raise ValueError(f"params.start {list(start)} is blocked or off the map")
    check_reachable(world, start, goal, "params.goal")
    return start, goal


class Learn(Executor[LearnParams]):
    params_type = LearnParams

    def __init__(self, ctx: TaskContext, params: LearnParams) -> None:
        super().__init__(ctx, params)
        self.algorithm, self.episodes, self.alpha = params.algorithm, params.episodes, params.alpha
        self.start_cell, self._goal = _ends(ctx.robot, params)
        self.seed = params.seed if params.seed is not None else int(ctx.robot.task_rng.integers(2**31))
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._episode = 0
        self._reported = 0
        self._outcome: tuple[TrainResult, int | None, int] | None = None
        self._error: str | None = None
        self._thread: threading.Thread | None = None
        self._t0 = 0.0

    @classmethod
    def estimate(cls, robot: Qubot, params: LearnParams) -> Estimate:
        try:
            _ends(robot, params)
        except ValueError as exc:
            raise Decline(str(exc)) from None
        return Estimate(start=None, work=params.episodes / EPISODES_PER_TICK_ESTIMATE)

    @property
    def goal(self) -> Cell | None:
        return self._goal

    def progress(self) -> dict[str, int]:
        return {"episodes_done": self._episode, "episodes": self.episodes}

    def start(self) -> None:
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._work, name=f"learn {self.ctx.task_id}", daemon=True)
        self._thread.start()

    def _progress(self, episode: int, _total: int) -> None:
        self._episode = episode
        if self._cancel.is_set():
            raise _Canceled()

    def _work(self) -> None:
        try:
            world = self.ctx.robot.world
            res = train(
                world,
                self.algorithm,
                self.episodes,
                self.alpha,
                seed=self.seed,
                start=self.start_cell,
                goal=self._goal,
                progress=self._progress,
            )
            rollout, pairs = self._rollout(res)
            self._outcome = (res, rollout, pairs)
        except _Canceled:
            pass
        except Exception as exc:  # a learner error fails the task, never the qubot
            self._error = f"{type(exc).__name__}: {exc}"
        finally:
            self._done.set()

    def _rollout(self, res: TrainResult) -> tuple[int | None, int]:
        """Act by measuring the stored action registers, from start to goal (capped)."""
        if res.amplitudes is None:
            return None, 0
        robot = self.ctx.robot
        robot.store_amplitudes(res.amplitudes)
        cell, cap, pairs = self.start_cell, 2 * robot.world.n_states, 0
        for moves in range(1, cap + 1):
            if self._cancel.is_set():
                raise _Canceled()
            move, transfer = robot.policy_step(cell)
            pairs += transfer.pairs_used
            cell = move.after
            if cell == self._goal:
                return moves, pairs
        return None, pairs

    def _result(self, res: TrainResult, rollout: int | None, pairs: int) -> dict[str, Any]:
        curve = np.asarray(res.curve, dtype=float)
        bucket = max(1, int(np.ceil(curve.size / MAX_CURVE)))
        if bucket > 1:
            n = curve.size // bucket * bucket
            shown = [round(float(x), 2) for x in curve[:n].reshape(-1, bucket).mean(axis=1)]
        else:
            shown = [int(x) for x in curve]
        return LearnResult.model_validate(
            {
                "algorithm": res.algorithm,
                "alpha": res.alpha,
                "episodes": self.episodes,
                "seed": res.seed,
                "start": list(self.start_cell),
                "goal": list(self._goal),
                "curve": shown,
                "curve_bucket": bucket,
                "final_moves": int(res.curve[-1]),
                "greedy_path_length": res.greedy_path_length,
                "optimum": res.optimum,
                "converged_episode": res.converged_episode,
                "policy_rollout_moves": rollout,
                "bus_pairs_used": pairs,
                "elapsed_s": round(time.monotonic() - self._t0, 3),
            }
        ).model_dump()

    def tick(self) -> Step:
        if self._done.is_set():
            if self._error is not None:
                return Step.fail(self._error)
            if self._outcome is None:
                return Step.fail("learning stopped before it finished")
            res, rollout, pairs = self._outcome
            gamma = DEFAULT_HYPER[parse_algorithm(self.algorithm)[0]]["gamma"]  # train() uses the defaults
            self.ctx.robot.remember(
                LearnedPolicy(res.algorithm, self._goal, res.values, res.table, res.amplitudes, gamma)
            )
            return Step.complete(self._result(res, rollout, pairs))
        step = max(1, self.episodes // 10)
        if self._episode - self._reported >= step:
            self._reported = self._episode
            return Step(progress={"episode": self._episode, "episodes": self.episodes})
        return Step()

    def cancel(self) -> None:
        self._cancel.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
