"""`qubot-fleet bench chaos --seed S --minutes M`: a fleet attacked on a seeded schedule
(`bench.chaos`): qubot kills, router blips, a mainframe kill, a full ledger disk where
root may mount a tmpfs. Exit code 1 unless every check held."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import work_dir

COMMAND = ("bench", "chaos")
HELP = "attack a fleet for M minutes (kills, router blips, a mainframe kill, a full disk); check every task ended once"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--seed", type=int, default=0, help="seed of the attack schedule and the goals (default 0)")
    add("--minutes", type=float, default=1.0, help="how long tasks are submitted and the fleet attacked (default 1)")
    add("--qubots", type=int, default=4, help="qubot processes (default 4)")
    add("--concurrency", type=int, default=None, help="tasks in flight (default: 2 per qubot)")
    add("--rate", type=float, default=10.0, help="qubot tick rate, Hz (default 10)")
    add("--run-dir", default=None, help="keep logs, ledger and recordings here (default: temporary)")
    add("--json", metavar="FILE", default=None, help="also write the result as JSON")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import output_folders, require

    require(
        (args.seed >= 0, f"--seed must be >= 0, got {args.seed}"),
        (0 < args.minutes <= 24 * 60, f"--minutes must be in (0, 1440], got {args.minutes:g}"),
        (1 <= args.qubots <= 64, f"--qubots must be in 1..64, got {args.qubots}"),
        (args.concurrency is None or args.concurrency >= 1, "--concurrency must be positive"),
        (args.rate > 0, "--rate must be positive"),
    )
    output_folders(("--json", args.json))
    from qubot_fleet.bench.chaos import run_chaos

    ui.line(machine_line())
    with work_dir(args.run_dir, "bench-chaos-") as run_dir, ui.progress(None, "bench chaos") as bar:
        try:
            r = run_chaos(args.seed, args.minutes, run_dir, args.qubots, args.rate, args.concurrency, bar)
        except RuntimeError as exc:  # a process that would not start: its log says why
            raise CliError(str(exc).splitlines()[0]) from None
    ui.line(f"bench chaos --seed {args.seed} --minutes {args.minutes:g} --qubots {args.qubots}: {r.seconds:.0f} s")
    attacks = ", ".join(
        f"{k} {r.attacks.get(k, 0)}" for k in ("qubot-kill", "router-blip", "mainframe-kill", "disk-full")
    )
    ui.line(f"attacks: {attacks}" + (f" (not made: {'; '.join(r.skipped)})" if r.skipped else ""))
    ui.line(f"tasks: {r.submitted} answered, {r.refused} refused (ledger-full), states {r.states}")
    ui.table(["check", "held", "detail"], [[c.name, "yes" if c.held else "NO", c.detail] for c in r.checks])
    if args.json:
        Path(args.json).write_text(json.dumps(r.to_json(), indent=1))
    return 0 if r.held else 1
