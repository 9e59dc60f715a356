"""Navigate tasks on a crowded floor, in one process: how many end completed and failed.

Real runtimes, robots, executors and one traffic schedule (`robot/crowd.py`), ticked in a
seeded order; each idle qubot gets a navigate task to a random free cell until the last
400 ticks. The count is deterministic for a seed, so two versions of the traffic rules
compare on the same stream (docs/traffic.md quotes it).

    python -m qubot_fleet.bench.crowd_floor --qubots 16 --ticks 1500 --seed 1
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from qubot_fleet.robot.crowd import Crowd
from qubot_fleet.robot.traffic import joint_solver
from qubot_fleet.world.grid import load_world

__all__ = ["run_floor"]


def run_floor(world_name: str, qubots: int, ticks: int, seed: int, patience_s: float) -> collections.Counter[str]:
    """Final events of the run by kind (completed, failed)."""
    world = load_world(world_name)
    free = world.free_cells()
    rng = np.random.default_rng(seed)
    starts = [free[i] for i in rng.choice(len(free), qubots, replace=False)]
    floor = Crowd(world, starts, seed=seed, solver_for=joint_solver, decision_budget=6)
    k = 0
    for tick in range(ticks):
        for i, fq in enumerate(floor.qubots):
            if fq.runtime.snapshot().task_id is None and tick < ticks - 400:
                floor.assign(i, f"t{k:04d}", free[int(rng.integers(len(free)))], wait_s=patience_s)
                k += 1
        floor.tick()
    return collections.Counter(ev.event for ev in floor.finals().values())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m qubot_fleet.bench.crowd_floor", description=__doc__.splitlines()[0])
    p.add_argument("--map", default="rooms_with_corridor", help="shipped world (default rooms_with_corridor)")
    p.add_argument("--qubots", type=int, default=16, help="qubots on the floor (default 16)")
    p.add_argument("--ticks", type=int, default=1500, help="ticks of 0.1 s (default 1500)")
    p.add_argument("--seed", type=int, default=1, help="seed of starts, goals and tick order (default 1)")
    p.add_argument("--patience", type=float, default=30.0, help="a task's patience, s (default 30)")
    args = p.parse_args(argv)
    if args.qubots < 1 or args.ticks <= 400:
        p.error("--qubots must be >= 1 and --ticks > 400")
    counts = run_floor(args.map, args.qubots, args.ticks, args.seed, args.patience)
    print(f"{args.map}, {args.qubots} qubots, {args.ticks} ticks, seed {args.seed}: "
          f"completed {counts['completed']}, failed {counts['failed']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
