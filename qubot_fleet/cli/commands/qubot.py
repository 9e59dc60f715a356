"""`qubot-fleet qubot`: run one quantum robot on the mesh."""

from __future__ import annotations

import argparse
import os

COMMAND = ("qubot",)
HELP = "run one qubot (MQCU, controller/actuator, sensors) that bids for and executes tasks"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import cell
    from qubot_fleet.mesh.session import add_mesh_arguments
    from qubot_fleet.robot.decision import BACKENDS
    from qubot_fleet.ros2.flags import add_ros2_arguments
    from qubot_fleet.tasks.params import ID_PATTERN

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


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError
    from qubot_fleet.cli.flags import checked_id, checked_ros2, require
    from qubot_fleet.mesh.session import options_from_args
    from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
    from qubot_fleet.nodes.qkd_files import SECRET_ENV
    from qubot_fleet.nodes.qubot import QubotConfig, QubotNode
    from qubot_fleet.quantum.noise import parse_noise
    from qubot_fleet.quantum.qiskit_backend import qiskit_available

    stop = StopFlag()  # first: a signal during start-up still ends cleanly
    checked_id(args.id, "qubot id")
    checked_id(args.fleet, "fleet")
    require(
        (0.1 <= args.rate <= 1000, f"--rate must be in [0.1, 1000] Hz, got {args.rate:g}"),
        (args.seed >= 0, f"--seed must be >= 0, got {args.seed}"),
        (0.0 <= args.depolarizing <= 1.0, f"--depolarize must be in [0, 1], got {args.depolarizing:g}"),
        (args.anomalies >= 0, f"--anomalies must be >= 0, got {args.anomalies}"),
    )
    try:
        noise = parse_noise(args.noise)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.backend == "qiskit" and (reason := qiskit_available()) is not None:
        raise CliError(f"--backend qiskit: {reason}")
    domain = checked_ros2(args)
    config = QubotConfig(
        qubot_id=args.id,
        fleet=args.fleet,
        world=args.map,
        start=args.start,
        rate_hz=args.rate,
        seed=args.seed,
        anomalies=args.anomalies,
        site_seed=args.site_seed,
        depolarizing=args.depolarizing,
        noise=noise,
        backend=args.backend,
        qkd_secret=args.qkd_secret or os.environ.get(SECRET_ENV) or None,
        traffic=args.traffic == "on",
        position_file=args.position_file,
        ros2=domain,
    )
    try:
        node = QubotNode(config)
    except ValueError as exc:  # bad map, start cell off the map or blocked, too many anomalies, bad secrets
        raise CliError(str(exc)) from None
    init_zenoh_logging()
    return node.run(options_from_args(args), stop)
