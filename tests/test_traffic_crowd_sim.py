"""The traffic rules hold on a crowded floor whatever the order, the losses and the deaths.

Real runtimes, robots and executors (robot.crowd), one schedule, a seeded random tick
order, lost replies, lost, delayed and reordered state reports, and a qubot that stops
forever halfway. Checked at every single physical move, not only at the end: no qubot
enters a cell another stands on (so no shared cell and no swap), every qubot's cell is
held by it in the schedule's table, and every task ends, completed or failed with a
reason that names what it waited for.
"""

from __future__ import annotations

import numpy as np
import pytest

from qubot_fleet.robot.crowd import Crowd, Losses
from qubot_fleet.robot.traffic import joint_solver
from qubot_fleet.world.grid import load_world

BUDGET = 6  # Durr-Hoyer queries per decision: noisier choices, the same traffic rules, 10x faster


def run_floor(seed: int, n: int, ticks: int, losses: Losses, stop_at: int | None) -> Crowd:
    world = load_world("rooms_with_corridor")
    free = world.free_cells()
    rng = np.random.default_rng(seed)
    starts = [free[i] for i in rng.choice(len(free), n, replace=False)]
    floor = Crowd(
        world,
        starts,
        seed=seed,
        losses=losses,
        solver_for=lambda robot: joint_solver(robot),
        decision_budget=BUDGET,
    )
    tasks = 0
    for tick in range(ticks):
        for i, fq in enumerate(floor.qubots):
            if not fq.stopped and fq.runtime.snapshot().task_id is None and tick < ticks - 400:
                floor.assign(i, f"t{tasks:04d}", free[int(rng.integers(len(free)))], wait_s=20.0)
                tasks += 1
        if tick == stop_at:
            floor.stop(0)
        floor.tick()
        for fq in floor.qubots:  # the table always holds each qubot's physical cell
            assert floor.schedule.holder_of(fq.robot.cell) == fq.qubot_id, (tick, fq.qubot_id, fq.robot.cell)
    return floor


@pytest.mark.parametrize("seed", [3, 11])
def test_no_shared_cell_no_swap_and_every_task_ends(seed: int) -> None:
    losses = Losses(reply=0.1, state=0.1, delay=0.15)
    floor = run_floor(seed, n=7, ticks=900, losses=losses, stop_at=200)
    assert floor.violations == []
    assert len(floor.entries) > 300  # the fleet really moved
    finals = floor.finals()
    dead = floor.qubots[0]
    started = {ev.task_id for fq in floor.qubots for ev in fq.events if ev.event == "accepted"}
    unfinished = started - set(finals)
    assert unfinished <= {ev.task_id for ev in dead.events}, unfinished  # only the dead qubot's task
    failed = [ev for ev in finals.values() if ev.event == "failed"]
    assert all("no progress" in (ev.error or "") and "waiting for" in (ev.error or "") for ev in failed), failed
    completed = sum(ev.event == "completed" for ev in finals.values())
    assert completed >= 2 * len(failed), (completed, len(failed))
    # the dead qubot never moved again, and its cell stayed its own in the table
    assert all(tick <= 200 for tick, q, _, _ in floor.entries if q == dead.qubot_id)


def test_deadlocks_are_broken_by_joint_moves() -> None:
    floor = run_floor(5, n=8, ticks=700, losses=Losses(), stop_at=None)
    counts = floor.schedule.counts
    assert counts["deadlocks"] > 0 and counts["directives"] > 0
    assert floor.violations == []
    assert sum(fq.runtime.counts["completed"] for fq in floor.qubots) >= 20
