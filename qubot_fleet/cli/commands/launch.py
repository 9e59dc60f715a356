"""`qubot-fleet launch`: a router, the mainframe, qnet and N qubots, supervised."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError

COMMAND = ("launch",)
HELP = "start a fleet (router, mainframe, qnet, N qubots) and keep it running until Ctrl-C"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.ops.local_fleet import add_fleet_arguments

    add_fleet_arguments(parser)
    parser.add_argument(
        "--restart",
        choices=["on-failure", "never"],
        default="on-failure",
        help="restart a process that dies (default on-failure, with backoff)",
    )
    parser.add_argument(
        "--max-restarts", type=int, default=5, metavar="N", help="restarts per process before giving up (default: 5)"
    )
    parser.add_argument("--follow", action="store_true", help="show every process's output, each line as [name] ...")


def run(args: argparse.Namespace) -> int:
    import time

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.layout_file import write_fleet_layout
    from qubot_fleet.nodes.lifecycle import StopFlag
    from qubot_fleet.ops import local_fleet
    from qubot_fleet.ops.launcher import Fleet

    try:
        plan, specs, run_dir = local_fleet.plan_from_args(args)
    except local_fleet.PlanError as exc:
        raise CliError(str(exc)) from None
    ours = local_fleet.new_run_dir(run_dir)
    layout = write_fleet_layout(plan, specs, run_dir)
    with Fleet(specs, run_dir, restart=args.restart, max_restarts=args.max_restarts, start=plan.start) as fleet:
        t0 = time.monotonic()
        try:  # Ctrl-C here stops what started (the Fleet's exit) and ends with 130
            local_fleet.start(fleet, specs)
        except (RuntimeError, KeyboardInterrupt) as exc:
            fleet.stop()
            removed = local_fleet.remove_failed_run(run_dir, ours)
            if isinstance(exc, KeyboardInterrupt):
                raise
            after = f"\n(the run folder {run_dir} was removed)" if removed else f"\n(logs kept in {run_dir})"
            raise CliError(str(exc) + after) from None
        stop = StopFlag()  # only now: during start-up Ctrl-C interrupts at once
        qnet = "qnet, " if plan.qnet else ""
        n = len(local_fleet.qubot_names(specs))
        how = "forked by a zygote" if fleet.zygote is not None and plan.start == "zygote" else "spawned"
        ui.line(
            f"fleet {plan.fleet!r} up in {time.monotonic() - t0:.1f} s: router {plan.endpoint}, mainframe, {qnet}{n} qubots ({how})"
        )
        ui.line(f"  logs:      {run_dir}/*.log")
        ui.line(f"  recording: {plan.record}")
        for note in plan.notes:
            ui.line(f"  note:      {note}")
        if plan.foxglove:
            ui.line(f"  foxglove:  ws://{plan.foxglove}, read-only (Open connection, Foxglove WebSocket)")
            ui.line(f"  layout:    {layout}")
        ui.line(f"  ledger:    {plan.db}")
        ui.line(f"  try:       qubot-fleet status -e {plan.endpoint}")
        ui.line("Ctrl-C stops the fleet.")
        follower = local_fleet.LogFollower(fleet) if args.follow else None

        def done() -> bool:
            for name, text in follower.lines() if follower is not None else []:
                ui.line(f"[{name}] {text}")
            return stop.is_set()

        fleet.supervise(done)
        ui.line("stopping the fleet ...")
    ui.line(f"stopped; recording in {plan.record}; replay: qubot-fleet replay info {plan.record}")
    return 0
