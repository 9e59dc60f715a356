"""`qubot-fleet experiment qrl`: the paper's Fig. 4 (QRL per stepsize beside the classical
rules); with any study option (--preset, --worlds, --slip, --jobs, --summary-json,
--cooperative, --window, --max-moves) the QRL study of docs/learning.md instead."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError, ui

COMMAND = ("experiment", "qrl")
HELP = "the paper's Fig. 4 (QRL per stepsize, classical baselines); with --preset paper-study the whole QRL study"
_STUDY = ("preset", "worlds", "slip", "jobs", "summary_json", "cooperative", "window", "max_moves")
# The experiments' value names (BadValue.name) as this command's flags.
_FLAGS = {
    "alphas": "--alphas", "seeds": "--seeds", "episodes": "--episodes", "max_steps": "--max-steps",
    "slips": "--slip", "window": "--window", "coop_sizes": "--cooperative", "jobs": "--jobs",
    "plot": "--plot", "plot_path": "--plot", "csv_path": "--csv",
}  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.experiments.qrl_config import PRESETS, STUDY_ALGORITHMS
    from qubot_fleet.learning.base import DEFAULT_HYPER

    a = parser.add_argument
    a("--map", default="rooms_with_corridor", help="Fig. 4: shipped world, map FILE or maze-RxC-SEED")
    a("--alphas", type=float, nargs="+", metavar="A", help="stepsizes (Fig. 4: 0.02-0.2; study: 0.02-1.0)")
    a("--seeds", type=int, help="seeds 0..N-1 (Fig. 4: 20; study: the preset's)")
    a("--episodes", type=int, help="episodes per seed (Fig. 4: 400; study: the preset's horizon)")
    a("--max-steps", type=int, help="moves before an episode is cut off (default 1000)")
    a("--algorithms", nargs="+", metavar="ALG", help=f"default: all of {' '.join(STUDY_ALGORITHMS)}")
    a("--sweep-baselines", action="store_true", help="Fig. 4: the baselines at every --alphas too")
    a("--goal-reward", type=float, help="reward for entering the goal (default 100)")
    a("--step-reward", type=float, help="reward for an ordinary move (default 0)")
    a("--blocked-reward", type=float, help="reward for a blocked move (default -1)")
    a("--lam", type=float, help=f"Fig. 4: qrl's lambda (default {DEFAULT_HYPER['qrl']['lam']:g})")
    a("--k", type=float, help=f"Fig. 4: qrl-grover's k (default {DEFAULT_HYPER['qrl-grover']['k']:g})")
    a("--k-aa", type=float, help=f"Fig. 4: qrl-grover-aa's k (default {DEFAULT_HYPER['qrl-grover-aa']['k']:g})")
    a("--csv", metavar="FILE", help="Fig. 4: every episode; study: one row per configuration")
    a("--plot", metavar="PNG", help="draw the figure(s) (needs the plot extra)")
    a("--preset", choices=sorted(PRESETS), help="study: paper-study (the whole study) or quick")
    a("--worlds", nargs="+", metavar="W", help="study: worlds (shipped names, map files, maze-RxC-SEED)")
    a("--slip", type=float, nargs="+", metavar="P", help="study: slip probabilities (default 0 0.1 0.2)")
    a("--jobs", type=int, help="study: worker processes (spawn); default 1")
    a("--summary-json", metavar="FILE", help="study: one object per configuration, every measure and interval")
    a("--cooperative", type=lambda s: tuple(int(x) for x in s.split(",")), metavar="N,N", help="study: fleet sizes")
    a("--window", type=int, help="study: episodes the optimum must be held (early stop)")
    a("--max-moves", type=int, help="study: move budget per seed")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.experiments.errors import BadValue
    from qubot_fleet.experiments.qrl import TABLE_COLUMNS, fig4_main, rewards_from
    from qubot_fleet.experiments.qrl_config import PRESETS, with_overrides
    from qubot_fleet.experiments.qrl_report import StudyOutputs, run_and_report

    rewards = rewards_from(args.goal_reward, args.step_reward, args.blocked_reward)
    try:
        with ui.progress(None, "experiment qrl: episodes") as bar:
            progress = bar

            if any(getattr(args, f) is not None for f in _STUDY):
                if args.lam is not None or args.k is not None or args.k_aa is not None or args.sweep_baselines:
                    raise ValueError(
                        "the study tunes every exploration parameter; --lam/--k/--k-aa/--sweep-baselines are Fig. 4 options"
                    )
                cfg = with_overrides(
                    PRESETS[args.preset or "paper-study"], worlds=args.worlds and tuple(args.worlds),
                    slips=args.slip and tuple(args.slip), alphas=args.alphas and tuple(args.alphas), seeds=args.seeds,
                    episodes=args.episodes, max_steps=args.max_steps, algorithms=args.algorithms and tuple(args.algorithms),
                    coop_sizes=args.cooperative, window=args.window, max_moves=args.max_moves, rewards=rewards,
                )  # fmt: skip
                outputs = StudyOutputs(summary_json=args.summary_json, csv=args.csv, plot=args.plot)
                lines, report = run_and_report(cfg, outputs, jobs=args.jobs or 1, progress=progress), None
            else:
                hyper = {k: {p: v} for k, p, v in (("qrl", "lam", args.lam), ("qrl-grover", "k", args.k), ("qrl-grover-aa", "k", args.k_aa)) if v is not None}  # fmt: skip
                report = fig4_main(
                    args.map, args.alphas, 20 if args.seeds is None else args.seeds, 400 if args.episodes is None else args.episodes,
                    args.algorithms or list(PRESETS["paper-study"].algorithms), args.sweep_baselines, rewards,
                    args.max_steps, hyper, args.csv, args.plot, progress=progress,
                )  # fmt: skip
    except BadValue as exc:
        raise CliError(f"{_FLAGS.get(exc.name, exc.name)}: {exc.why}") from None
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if report is None:
        ui.line("\n".join(lines))
        return 0
    ui.line(report.intro)
    ui.table([TABLE_COLUMNS[0], *(ui.right(h) for h in TABLE_COLUMNS[1:])], report.rows, rule=True)
    ui.line("\n".join(report.notes))
    return 0
