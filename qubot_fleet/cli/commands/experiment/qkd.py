"""`qubot-fleet experiment qkd`: BB84's secret key rate against QBER and block size, beside the
finite-key bound and the asymptotic rate (`experiments.qkd`); `--fleet` runs real qkd tasks
between two qubot processes over qnet instead; `--cascade` prints Cascade's leak table."""

from __future__ import annotations

import argparse
import json

from qubot_fleet.cli import CliError

COMMAND = ("experiment", "qkd")
HELP = "BB84 key rate against QBER and block size (finite-key bound), or real qkd runs between qubots (--fleet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_force
    from qubot_fleet.tasks.params import QkdParams

    task = QkdParams.model_fields  # the qkd task owns the epsilons' defaults
    add = parser.add_argument
    qbers, sizes = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08], [1000, 2000, 5000, 10_000, 30_000, 100_000, 300_000]
    add("--qbers", type=float, nargs="+", default=qbers, metavar="Q", help="QBERs of the QBER sweep (0 ... 0.08)")
    add("--at-sizes", type=int, nargs="+", default=[10_000, 100_000], metavar="N", help="sifted blocks, QBER sweep")
    add("--sizes", type=int, nargs="+", default=sizes, metavar="N", help="sifted blocks, size sweep (1000 ... 300000)")
    add("--at-qbers", type=float, nargs="+", default=[0.01, 0.025, 0.05], metavar="Q", help="QBERs of the size sweep")
    add("--seeds", type=int, default=5, help="blocks per point (default 5)")
    add("--epsilon-sec", type=float, default=task["epsilon_sec"].default, help="secrecy (default %(default)g)")
    add("--epsilon-cor", type=float, default=task["epsilon_cor"].default, help="correctness (default %(default)g)")
    add("--plot", default=None, metavar="PNG", help="draw both sweeps with the bounds")
    add("--cascade", action="store_true", help="print Cascade's leak / (n h(Q)) at Q 2-5%% instead")
    add("--fleet", action="store_true", help="run --runs real qkd tasks between two qubot processes instead")
    add("--bits", type=int, default=16384, help="--fleet: qubits sent per run (default 16384)")
    add("--runs", type=int, default=3, help="--fleet: qkd tasks to run (default 3)")
    add("--eavesdrop", action="store_true", help="--fleet: an intercept-resend eavesdropper on q01-q02")
    add("--depolarize", type=float, default=0.0, metavar="P", help="--fleet: qnet's depolarizing probability")
    add("--loss", type=float, default=0.0, metavar="P", help="--fleet: qnet's loss probability")
    add("--seed", type=int, default=1, help="--fleet: qnet's seed (default 1)")
    add("--json", action="store_true", help="print the results as one JSON object")
    add_force(parser)


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import ui
    from qubot_fleet.cli.flags import needs, new_files
    from qubot_fleet.experiments import qkd, qkd_fleet

    if not (0 < args.epsilon_sec < 1 and 0 < args.epsilon_cor < 1) or not 1 <= args.seeds <= 1000:
        raise CliError("--epsilon-sec/--epsilon-cor must be in (0, 1) and --seeds in [1, 1000]")
    if any(not 0 <= q < 0.5 for q in [*args.qbers, *args.at_qbers]) or min(args.sizes + args.at_sizes) < 100:
        raise CliError("QBERs must be in [0, 0.5) and block sizes at least 100")
    new_files(args.force, ("--plot", args.plot))
    needs("matplotlib", "plot", "--plot", args.plot)
    if args.fleet:
        probabilities = (args.depolarize, args.loss)
        if not (
            16 <= args.bits <= 1_000_000
            and 1 <= args.runs <= 100
            and 0 <= min(probabilities) <= max(probabilities) <= 1
        ):
            raise CliError("--bits in [16, 1000000], --runs in [1, 100], --depolarize and --loss in [0, 1]")
        link = qkd_fleet.Link(args.eavesdrop, args.depolarize, args.loss, args.seed)
        params = {"epsilon_sec": args.epsilon_sec, "epsilon_cor": args.epsilon_cor}
        try:
            with ui.progress(args.runs, "qkd: runs") as bar:
                results = qkd_fleet.run_qkd(args.bits, args.runs, link, params, progress=bar)
        except RuntimeError as exc:
            raise CliError(str(exc).splitlines()[0]) from None
        summary = qkd_fleet.summarize(args.bits, link, results)
        if args.json:
            ui.line(json.dumps({"summary": summary, "runs": [r.model_dump() for r in results]}))
            return 0
        columns: list[str | ui.Column] = [*(ui.right(h) for h in qkd_fleet.RUN_HEADERS), "authentication or reason"]
        ui.table(columns, qkd_fleet.run_rows(results), title=qkd_fleet.head_line(summary))
        ui.line(qkd_fleet.qber_line(summary))
        return 0
    if args.cascade:
        rows = qkd.cascade_table([0.02, 0.03, 0.04, 0.05], [3000, 10_000, 100_000], args.seeds)
        if args.json:
            ui.line(json.dumps([r.__dict__ for r in rows]))
        else:
            ui.table([ui.right(h) for h in qkd.CASCADE_HEADERS], qkd.cascade_rows(rows), title="Cascade's leak")
        return 0
    eps = (args.epsilon_sec, args.epsilon_cor)
    with ui.progress(None, "qkd: key rate points") as bar:
        by_qber = qkd.key_rate_sweep(args.qbers, args.at_sizes, args.seeds, *eps, progress=bar)
        by_size = qkd.key_rate_sweep(args.at_qbers, args.sizes, args.seeds, *eps, progress=bar)
    if args.json:
        ui.line(json.dumps({"by_qber": [p.as_dict() for p in by_qber], "by_size": [p.as_dict() for p in by_size]}))
    else:
        columns = [ui.right(h) for h in qkd.RATE_HEADERS]
        ui.table(columns, qkd.rate_rows(by_qber), title="BB84 secret key rate against QBER")
        ui.table(columns, qkd.rate_rows(by_size), title="BB84 secret key rate against the sifted block")
        ui.line(qkd.RATE_NOTE)
    if args.plot:  # after the tables: a failed drawing never loses them
        qkd.plot_rates(args.plot, by_qber, by_size, *eps)
        ui.line(f"wrote {args.plot}", err=args.json)
    return 0
