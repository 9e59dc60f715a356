"""The qubot process: `python -m qubot_fleet.nodes.qubot --id q01` (or `qubot-fleet qubot`).

One OS process per robot: its flags become a QubotConfig (which checks its own ranges),
the config a QubotNode (nodes/qubot_node.py: the wires around a robot.QubotRuntime),
and the node runs until SIGINT or SIGTERM. A bad option is one line and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from pydantic import ValidationError

from qubot_fleet.mesh.session import add_mesh_arguments, options_from_args
from qubot_fleet.nodes.entry import UsageError, run_main, usage_error
from qubot_fleet.nodes.flags import cell, checked_ros2
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
from qubot_fleet.nodes.qkd_files import SECRET_ENV
from qubot_fleet.nodes.qubot_config import QubotConfig
from qubot_fleet.nodes.qubot_node import QubotNode
from qubot_fleet.robot.decision import BACKENDS
from qubot_fleet.ros2.flags import add_ros2_arguments
from qubot_fleet.tasks.params import ID_PATTERN

# QubotConfig's field -> the flag that sets it, for the one line of a refused value
FLAGS = {
    "qubot_id": "--id",
    "rate_hz": "--rate",
    "seed": "--seed",
    "anomalies": "--anomalies",
    "depolarizing": "--depolarize",
    "noise": "--noise",
}


def config_from_args(args: argparse.Namespace) -> QubotConfig:
    """The flags as a QubotConfig; a value it refuses is a UsageError naming the flag."""
    try:
        return QubotConfig(
            qubot_id=args.id,
            fleet=args.fleet,
            world=args.map,
            start=args.start,
            rate_hz=args.rate,
            seed=args.seed,
            anomalies=args.anomalies,
            site_seed=args.site_seed,
            depolarizing=args.depolarizing,
            noise=args.noise,
            backend=args.backend,
            qkd_secret=args.qkd_secret or os.environ.get(SECRET_ENV) or None,
            traffic=args.traffic == "on",
            position_file=args.position_file,
            ros2=checked_ros2(args),
        )
    except ValidationError as exc:
        raise usage_error(exc, FLAGS) from None


def run(args: argparse.Namespace) -> int:
    stop = StopFlag()  # first: a signal during start-up still ends cleanly
    config = config_from_args(args)
    try:
        node = QubotNode(config)
    except ValueError as exc:  # bad map, start cell off the map or blocked, too many anomalies, bad secrets
        raise UsageError(str(exc)) from None
    init_zenoh_logging()
    return node.run(options_from_args(args), stop)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--id", required=True, help=f"qubot id, e.g. q01 (matching {ID_PATTERN})")
    add("--fleet", default="default", help="fleet name (default: default)")
    add(
        "--map",
        default="rooms_with_corridor",
        metavar="NAME|FILE",
        help="world name or map file (default: %(default)s)",
    )
    add("--start", type=cell, metavar="ROW,COL", help="start cell (default: the map's S)")
    add("--rate", type=float, default=10.0, help="ticks (moves and state messages) per second (default 10)")
    add("--seed", type=int, default=0, help="seed of every random draw (measurements, noise; default 0)")
    add("--anomalies", type=int, default=0, help="dipole anomalies planted in the site's field (seeded; default 0)")
    add("--site-seed", type=int, default=0, help="seed of the site's anomalies, one per site (default 0)")
    add(
        "--depolarize",
        "--depolarizing",
        dest="depolarizing",
        type=float,
        default=0.0,
        help="Werner p of the bus's Bell pairs (fidelity 1 - p/2; default 0); --depolarizing is the old name",
    )
    add("--noise", default="none", metavar="SPEC", help="per-QCU noise, e.g. depolarizing=0.01,t1=50e-6 (default none)")
    add("--backend", default="numpy", choices=BACKENDS, help="decision rounds on the MQCU (numpy) or Qiskit's Sampler")
    qkd_help = "pre-shared secrets for each peer's first qkd (default: $QUBOT_FLEET_QKD_SECRET)"
    add("--qkd-secret", metavar="FILE", help=qkd_help)
    traffic_help = "on: every step granted by the mainframe's traffic schedule (docs/traffic.md); off: alone"
    add("--traffic", choices=("on", "off"), default="on", help=traffic_help)
    add("--position-file", metavar="FILE", help="keep the qubot's cell here, to resume in it after a restart")
    add_ros2_arguments(parser, "its pose, readings and diagnostics")
    add_mesh_arguments(parser, mode_note="; `launch` runs its qubots as clients of its router")


def main(argv: list[str] | None = None) -> int:
    return run_main("qubot", str(__doc__).split("\n", 1)[0], add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
