"""`qubot-fleet bench qrl`: episodes per second of each learner across a batch of seeds.

Yardstick (same run): random walkers stepping the same world for the same number of
seeds, no learner; ratio = learner steps/s over walker steps/s.
"""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError

COMMAND = ("bench", "qrl")
HELP = "episodes/s of qrl, qrl-grover(-aa), q-learning and sarsa across N seeds vs a random walk"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.learning.base import ALGORITHMS

    parser.add_argument(
        "--algorithms",
        nargs="+",
        default=list(ALGORITHMS),
        metavar="NAME",
        help=f"learners to time (default: {' '.join(ALGORITHMS)})",
    )
    parser.add_argument("--seeds", type=int, default=20, help="seeds trained together (default 20)")
    parser.add_argument("--episodes", type=int, default=30, help="episodes per seed (default 30)")
    parser.add_argument("--alpha", type=float, default=0.05, help="learning rate (default 0.05)")
    parser.add_argument("--map", default="rooms_with_corridor", help="shipped world or map file")
    parser.add_argument("--max-steps", type=int, default=2000, help="moves before an episode is cut (default 2000)")
    parser.add_argument("--walk-steps", type=int, default=5000, help="yardstick steps per walker (default 5000)")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench import qrl as bench
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui
    from qubot_fleet.learning.learners import parse_algorithm
    from qubot_fleet.world.grid import load_world

    if args.seeds < 1 or args.episodes < 1 or args.max_steps < 1 or args.walk_steps < 1:
        raise CliError("--seeds, --episodes, --max-steps and --walk-steps must be positive")
    try:
        for name in args.algorithms:
            parse_algorithm(name)
        world = load_world(args.map)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    ui.line(machine_line())
    seeds = list(range(args.seeds))
    ui.line(
        f"bench qrl: {world.name} ({world.rows}x{world.cols}), {args.seeds} seeds x {args.episodes} episodes", err=True
    )
    rows, walks = [], []
    for name in args.algorithms:
        # the yardstick right before each learner: on a shared machine the load moves
        walks.append(bench.random_walk_steps_per_s(world, args.seeds, args.walk_steps))
        with ui.progress(None, f"  {name} episodes (all seeds)") as bar:
            r = bench.learner_rate(world, name, seeds, args.episodes, args.alpha, args.max_steps, progress=bar)
            bar.update(text=f"{r.episodes_per_s:,.0f} episodes/s", force=True)
        rows.append(bench.row(r, walks[-1]))
    ui.line(
        f"yardstick: random walk, {args.seeds} walkers, no learner: {min(walks):,.0f}-{max(walks):,.0f} steps/s "
        f"(measured before each learner, same run)"
    )
    ui.table(bench.HEADERS, rows, markdown=True)
    return 0
