"""`qubot-fleet bench soak`: many tasks while qubots are SIGKILLed on a schedule (`bench.soak`).

Exit code 1 unless no task was lost and none ran twice. The defaults are a smoke test
of about a minute; the issue's soak is `--qubots 16 --tasks 1000 --kill-every 30`.
"""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import check_map, work_dir

COMMAND = ("bench", "soak")
HELP = "soak the fleet: tasks while qubots are SIGKILLed; lost, run twice, mainframe memory, recorder loss"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--qubots", type=int, default=4, help="qubot processes (default 4)")
    add("--tasks", type=int, default=40, help="navigate tasks to run (default 40)")
    add(
        "--kill-every",
        type=float,
        default=10.0,
        metavar="S",
        help="SIGKILL one qubot (one holding a task if any) every S seconds; 0: never (default 10)",
    )
    add("--concurrency", type=int, default=None, help="tasks in flight (default: 2 per qubot)")
    add("--rate", type=float, default=10.0, help="qubot tick rate, Hz (default 10)")
    add("--map", default="rooms_with_corridor", help="shipped world name or map file")
    add("--seed", type=int, default=0, help="seed of goals and kill choices (default 0)")
    add(
        "--max-attempts",
        type=int,
        default=3,
        metavar="N",
        help="the mainframe's --max-attempts: a task whose qubot dies N times fails, and counts as lost (default 3)",
    )
    add("--sample", type=float, default=5.0, metavar="S", help="memory sample period (default 5 s)")
    add("--run-dir", default=None, help="keep logs, ledger and recording here (default: temporary)")
    add("--json", metavar="FILE", default=None, help="also write the figures as JSON")
    add("--plot", metavar="PNG", default=None, help="plot mainframe memory and progress over time")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, output_folders, require

    require(
        (
            args.qubots >= 1 and args.tasks >= 1 and args.rate > 0 and args.sample > 0,
            "--qubots, --tasks, --rate and --sample must be positive",
        ),
        (args.qubots <= 999, "--qubots: at most 999 processes"),
        (args.kill_every >= 0, f"--kill-every must be >= 0 seconds, got {args.kill_every:g}"),
        (args.concurrency is None or args.concurrency >= 1, "--concurrency must be positive"),
        (args.max_attempts >= 1, f"--max-attempts must be >= 1, got {args.max_attempts}"),
    )
    check_map(args.map)
    output_folders(("--json", args.json), ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    from qubot_fleet.bench.soak import SUMMARY_HEADERS, detail_lines, plot, run_soak, summary_rows

    ui.line(machine_line())
    with work_dir(args.run_dir, "bench-soak-") as run_dir, ui.progress(None, "bench soak") as bar:
        try:
            r = run_soak(
                args.qubots,
                args.tasks,
                args.kill_every,
                run_dir,
                rate=args.rate,
                concurrency=args.concurrency,
                world_name=args.map,
                seed=args.seed,
                sample_s=args.sample,
                max_attempts=args.max_attempts,
                progress=bar,
            )
        except RuntimeError as exc:  # a process that would not start: its log says why
            raise CliError(str(exc).splitlines()[0]) from None
    ui.line(
        f"bench soak --qubots {args.qubots} --tasks {args.tasks} --kill-every {args.kill_every:g} "
        f"--rate {args.rate:g} --seed {args.seed}"
    )
    ui.table(SUMMARY_HEADERS, summary_rows(r), markdown=True)
    for text in detail_lines(r):
        ui.line(text)
    if args.json:
        Path(args.json).write_text(json.dumps(r.to_json(), indent=1))
    if args.plot:
        plot(r, args.plot)
        ui.line(f"plot: {args.plot}")
    return 0 if not r.lost and not r.run_twice else 1
