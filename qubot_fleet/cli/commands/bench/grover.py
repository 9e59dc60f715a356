"""`qubot-fleet bench grover`: time one Grover iteration on every path, in one run
(`bench.grover`): dense, subspace, gate-level, qiskit-aer and qulacs against a numpy copy."""

from __future__ import annotations

import argparse

from qubot_fleet.cli import CliError

COMMAND = ("bench", "grover")
HELP = "time one Grover iteration: dense, subspace, gate-level, qiskit-aer, qulacs vs a numpy copy"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--qubits", type=int, nargs="+", default=[16, 20, 24], metavar="N", help="register sizes (default 16 20 24)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per measurement, best kept (default 5)")
    parser.add_argument("--no-external", action="store_true", help="skip qiskit-aer and qulacs even if installed")
    parser.add_argument(
        "--gate-level-max",
        type=int,
        default=20,
        help="largest register for our own gate-level run (default 20; slow beyond)",
    )


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.bench.grover import HEADERS, memory_needed, missing_external, rows, time_grover
    from qubot_fleet.cli import ui

    if any(not 2 <= n <= 30 for n in args.qubits):
        raise CliError(f"--qubits must be in 2..30, got {args.qubits}")
    need, free = memory_needed(args.qubits)
    if free is not None and need > 0.8 * free:
        raise CliError(
            f"--qubits {max(args.qubits)} needs about {need / 2**30:.1f} GiB, only {free / 2**30:.1f} GiB free"
        )
    if args.repeats < 1:
        raise CliError(f"--repeats must be >= 1, got {args.repeats}")
    external = not args.no_external
    with ui.progress(None, "bench grover") as bar:
        timings = time_grover(args.qubits, args.repeats, args.gate_level_max, external, bar.forced())
    ui.table(
        [ui.right(h) for h in HEADERS],
        rows(timings),
        title="one Grover iteration (oracle + diffusion), complex128 state vector; best of repeats",
        rule=True,
    )
    missing = missing_external()
    if missing and external:
        ui.line(f"not installed: {', '.join(missing)} (pip install 'qubot-fleet[bench]')")
    return 0
