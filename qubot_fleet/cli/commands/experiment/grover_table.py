"""`qubot-fleet experiment grover-table`: the paper's Table 1, measured on the simulator.

Classical vs quantum planning cost for N_s states and N_a actions, the analytic Grover
count and the oracle queries measured by running the search (`experiments.grover_table`),
with the success rate over --trials against the bound 1 - M/N; a compact table that fits 80
columns (`--wide`: every column), optionally a CSV and a PNG.
"""

from __future__ import annotations

import argparse
from pathlib import Path

COMMAND = ("experiment", "grover-table")
HELP = "Table 1: classical vs Grover action-search cost, measured on the simulator"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_force

    parser.add_argument("--states", type=int, default=10_000, help="number of states N_s (default 10^4)")
    parser.add_argument(
        "--actions", type=float, nargs="+", default=None, metavar="N_A", help="action counts (default 1e2 1e3 ... 1e8)"
    )
    parser.add_argument("--trials", type=int, default=200, help="searches per action count (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the numpy Generator (default 0)")
    parser.add_argument(
        "--dense-max-qubits",
        type=int,
        default=22,
        help="use the dense state vector up to this many qubits (default 22)",
    )
    parser.add_argument(
        "--dense-budget",
        type=float,
        default=2.0**30,
        help="amplitude-iterations per dense row; sets how many distinct marked "
        "actions are evolved (default 2^30, about a second or two)",
    )
    parser.add_argument("--out", default=None, metavar="CSV", help="also write every column as CSV to this file")
    parser.add_argument("--plot", default=None, metavar="PNG", help="also plot the table to this PNG")
    parser.add_argument("--wide", action="store_true", help="print every column (default: the 80-column table)")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, new_files, require
    from qubot_fleet.experiments import grover_table as gt

    actions = gt.DEFAULT_ACTIONS if args.actions is None else tuple(int(a) for a in args.actions)
    ok = all(2 <= a <= 2**60 for a in actions) and all(a == int(a) for a in args.actions or ())
    require(
        (ok, f"--actions must be whole numbers in [2, 2^60], got {args.actions}"),
        (args.trials >= 1, f"--trials must be >= 1, got {args.trials}"),
        (args.states >= 1, f"--states must be >= 1, got {args.states}"),
        # a dense row holds ~4 vectors: 4 GiB at 26 qubits
        (0 <= args.dense_max_qubits <= 26, f"--dense-max-qubits must be in 0..26, got {args.dense_max_qubits}"),
    )
    new_files(args.force, ("--out", args.out), ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    rng = np.random.default_rng(args.seed)
    rows = []
    for a in actions:
        with ui.progress(args.trials, f"grover-table N_a={gt.fmt_count(a)}: trials") as bar:
            row = gt.grover_table_row(
                a,
                rng,
                n_states=args.states,
                trials=args.trials,
                dense_max_qubits=args.dense_max_qubits,
                dense_budget=args.dense_budget,
                progress=bar,
            )
            bar.update(text=f"{row.path}, {row.qubits} qubits, {row.seconds:.1f} s")
        rows.append(row)
    title = f"Table 1 measured: N_s = {args.states}, one marked action per state, "
    title += f"{args.trials} trials, seed {args.seed}"
    headers, body = (gt.HEADERS, gt.table_rows(rows)) if args.wide else (gt.COMPACT_HEADERS, gt.compact_rows(rows))
    ui.table([ui.right(h) for h in headers], body, title=title, rule=True)
    if not args.wide:
        ui.line(gt.COMPACT_LEGEND)
    ui.line(gt.bound_line(rows))
    if args.out:
        gt.write_csv(rows, Path(args.out))
        ui.line(f"wrote {args.out}")
    if args.plot:
        gt.plot(rows, Path(args.plot), args.states)
        ui.line(f"wrote {args.plot}")
    return 0
