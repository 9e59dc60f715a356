"""`qubot-fleet bench recorder`: the highest message rate the recorder sustains without loss.

In one run, on one router: a bare zenoh subscriber (counts only) and the recorder
(`Recorder` + `RecordingSubscriber`, what `qubot-fleet record` runs), each ramped until
it loses, then bisected to 5%; the bare Foxglove SDK writer, a bare `mcap` Writer and
`Recorder.record_sample` in this process, no mesh.
Ratios are against the bare subscriber (mesh) and the bare Writer (file).
"""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError
from qubot_fleet.cli.commands.bench.common import work_dir

COMMAND = ("bench", "recorder")
HELP = "ramp the recorder until it loses messages; vs a bare zenoh subscriber and a bare mcap Writer"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--start-rate", type=float, default=1000.0, help="first rate, messages/s (default 1000)")
    parser.add_argument("--factor", type=float, default=2.0, help="rate multiplier per step (default 2)")
    parser.add_argument("--max-rate", type=float, default=256000.0, help="stop ramping above this (default 256000)")
    parser.add_argument("--seconds", type=float, default=1.0, help="seconds per step (default 1)")
    parser.add_argument(
        "--grace", type=float, default=1.0, help="seconds after a step for the sink to finish writing (default 1)"
    )
    parser.add_argument(
        "--refine", type=int, default=8, help="most bisection steps after the first loss, to 5%% (default 8)"
    )
    parser.add_argument(
        "--qubots", type=int, default=8, help="stand-in qubots (keys) the load is spread over (default 8)"
    )
    parser.add_argument(
        "--writer-messages",
        type=int,
        default=20000,
        help="messages for the in-process mcap Writer and Recorder yardsticks (default 20000)",
    )
    parser.add_argument("--plot", default=None, metavar="PNG", help="also draw written vs sent for both sinks")
    parser.add_argument("--out-dir", default=None, help="keep the recordings here (default: a temporary folder)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from qubot_fleet.bench import recorder as bench
    from qubot_fleet.bench.measure import machine_line
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs

    needs("matplotlib", "plot", "--plot", args.plot)
    if args.start_rate <= 0 or args.factor <= 1 or args.seconds <= 0 or args.qubots < 1 or args.writer_messages < 1:
        raise CliError("--start-rate, --seconds, --qubots and --writer-messages must be positive and --factor > 1")
    if args.max_rate < args.start_rate:
        raise CliError("--max-rate must be at least --start-rate")
    ui.line(machine_line())
    ui.line(
        f"bench recorder: {args.qubots} stand-in qubots, {args.seconds:g} s steps from {args.start_rate:g}/s x{args.factor:g}",
        err=True,
    )
    with work_dir(args.out_dir, "bench-recorder-") as workdir, ui.progress(None, "bench recorder") as bar:
        b = bench.run_recorder_bench(
            args.start_rate,
            args.factor,
            args.max_rate,
            args.seconds,
            args.qubots,
            args.grace,
            args.refine,
            args.writer_messages,
            workdir,
            progress=bar.forced(),
        )
    ui.table(bench.STEP_HEADERS, bench.step_rows(b), markdown=True)
    ui.line()
    ui.line(bench.yardstick_line(b))
    ui.table(bench.SUMMARY_HEADERS, bench.summary_rows(b), markdown=True)
    if args.plot:
        from qubot_fleet.bench.plots import plot_recorder

        ui.line(f"plot: {plot_recorder([b.bare, b.recorder], Path(args.plot))}")
    ui.line(bench.goal_line(b))
    return 0
