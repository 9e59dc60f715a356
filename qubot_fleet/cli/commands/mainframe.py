"""`qubot-fleet mainframe`: the fleet's dispatcher, task ledger and recorder, as one process."""

from __future__ import annotations

import argparse

COMMAND = ("mainframe",)
HELP = "run the mainframe: hand out tasks by auction, keep the ledger, record the mesh to MCAP"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import add_live_arguments, address, duration, size
    from qubot_fleet.dispatch.config import AUCTIONS
    from qubot_fleet.mesh.session import add_mesh_arguments
    from qubot_fleet.ros2.flags import add_ros2_arguments

    add = parser.add_argument
    add("--fleet", default="default", help="fleet name (default: default)")
    add("--db", default="fleet.db", metavar="FILE", help="SQLite task ledger (default: fleet.db)")
    add("--record", metavar="FILE", help="record every sample on the mesh to this MCAP file")
    add("--overwrite", action="store_true", help="replace an existing --record file (default: FILE.1.mcap, ...)")
    add("--foxglove", type=address, metavar="[HOST:]PORT", help="serve the live view to Foxglove (e.g. 8765)")
    add("--map", metavar="WORLD", help="world (shipped name or map file): drawn, and the traffic schedule's floor")
    add("--split-size", type=size, metavar="SIZE", help="start a new MCAP file past this size (e.g. 500M)")
    add("--split-duration", type=duration, metavar="DURATION", help="start a new MCAP file after this long (e.g. 15m)")
    attempts = "attempts before a task whose qubot keeps vanishing fails (default: 3)"
    add("--max-attempts", type=int, default=3, metavar="N", help=attempts)
    add("--bid-window", type=float, default=0.2, metavar="S", help="auction window in seconds (default: 0.2)")
    batch = f"batch (default): one round prices up to {AUCTIONS['batch']} tasks, min-cost matching; single: one task"
    add("--auction", choices=sorted(AUCTIONS), default="batch", help=batch)
    silent = "withdraw a task silent this long (default: 15)"
    add("--progress-deadline", type=float, default=15.0, metavar="S", help=silent)
    ack = "wait for each Ack this long before retrying (default: 1)"
    add("--assign-timeout", type=float, default=1.0, metavar="S", help=ack)
    add_ros2_arguments(parser, "the map (latched) and a marker per qubot")
    add_live_arguments(parser, calls=True)
    add_mesh_arguments(parser)


def build_options(args: argparse.Namespace):  # -> MainframeOptions
    """Check the flags and turn them into MainframeOptions; CliError names what was wrong."""
    from pathlib import Path

    from qubot_fleet.cli.flags import checked_id, checked_ros2, live_access, output_folders, require, world
    from qubot_fleet.dispatch.config import AUCTIONS
    from qubot_fleet.dispatch.dispatcher import DispatcherConfig
    from qubot_fleet.nodes.mainframe.node import MainframeOptions

    checked_id(args.fleet, "fleet")
    require(
        (args.max_attempts >= 1, f"--max-attempts must be >= 1, got {args.max_attempts}"),
        (0 < args.bid_window <= 60, f"--bid-window must be in (0, 60] seconds, got {args.bid_window:g}"),
        (args.progress_deadline > 0, f"--progress-deadline must be > 0 seconds, got {args.progress_deadline:g}"),
        (0 < args.assign_timeout <= 60, f"--assign-timeout must be in (0, 60] seconds, got {args.assign_timeout:g}"),
        ((args.split_size or 4096) >= 4096, f"--split-size must be at least 4096 bytes, got {args.split_size}"),
        (Path(args.db).parent.is_dir(), f"--db: folder {Path(args.db).parent} does not exist"),
    )
    output_folders(("--record", args.record))
    return MainframeOptions(
        fleet=args.fleet,
        db=str(Path(args.db)),
        record=args.record,
        world=world(args.map) if args.map else None,
        split_size=args.split_size,
        split_duration=args.split_duration,
        overwrite=args.overwrite,
        foxglove=args.foxglove,
        live=live_access(args),
        dispatch=DispatcherConfig(
            max_attempts=args.max_attempts,
            bid_window_s=args.bid_window,
            progress_every_s=args.progress_deadline,
            batch_max=AUCTIONS[args.auction],
        ),
        assign_timeout_s=args.assign_timeout,
        ros2=checked_ros2(args),
    )


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError
    from qubot_fleet.mesh.session import options_from_args
    from qubot_fleet.nodes.lifecycle import StopFlag
    from qubot_fleet.nodes.live_access import LiveAccessError
    from qubot_fleet.nodes.mainframe.ledger import LedgerError
    from qubot_fleet.nodes.mainframe.process import run_mainframe
    from qubot_fleet.recording.sdkfile import RecordingError

    opts = build_options(args)
    stop = StopFlag()
    try:
        return run_mainframe(opts, options_from_args(args), stop)
    except (LedgerError, RecordingError, LiveAccessError) as exc:
        raise CliError(str(exc)) from None
