"""The mainframe as a process: a session, the recorder when asked, the node, a clean stop.

`python -m qubot_fleet.nodes.mainframe` (or `qubot-fleet mainframe`) parses the flags at
the bottom into MainframeOptions and calls `run_mainframe`; so can a program that wants a
mainframe of its own (in its own process: never fork one that holds a zenoh session).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError

from qubot_fleet import __version__
from qubot_fleet.contract import messages as m
from qubot_fleet.dispatch.config import AUCTIONS, DispatcherConfig
from qubot_fleet.mesh.session import (
    MeshOptions,
    add_mesh_arguments,
    build_config,
    open_when_reachable,
    options_from_args,
)
from qubot_fleet.nodes.entry import UsageError, run_main, usage_error
from qubot_fleet.nodes.flags import (
    add_live_arguments,
    address,
    checked_ros2,
    duration,
    live_access,
    output_folders,
    size,
    world,
)
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
from qubot_fleet.nodes.live_access import LiveAccessError, secure_mesh
from qubot_fleet.nodes.mainframe.ledger import LedgerError
from qubot_fleet.nodes.mainframe.live import LiveView
from qubot_fleet.nodes.mainframe.node import Mainframe
from qubot_fleet.nodes.mainframe.options import MainframeOptions
from qubot_fleet.nodes.recorder import Recorder, RecordingSubscriber
from qubot_fleet.nodes.ros2_bridge import FleetRos2
from qubot_fleet.recording.sdkfile import RecordingError
from qubot_fleet.ros2.flags import add_ros2_arguments

log = logging.getLogger("qubot_fleet.mainframe")


def metadata(opts: MainframeOptions) -> dict[str, str]:
    """What the recording's metadata record says about this mainframe."""
    return {
        "fleet": opts.fleet,
        "qubot_fleet_version": __version__,
        "contract_version": str(m.CONTRACT_VERSION),
        "db": str(opts.db),
        "max_attempts": str(opts.dispatch.max_attempts),
        "bid_window_s": f"{opts.dispatch.bid_window_s:g}",
        "world": getattr(opts.world, "name", "") or "",
    }


def run_mainframe(opts: MainframeOptions, mesh: Any, stop: Any, ready: Callable[[], None] | None = None) -> int:
    """Open a session, serve until `stop` is set (SIGINT/SIGTERM with a StopFlag), finish
    the recording and the ledger. `mesh` is a MeshOptions (or argparse Namespace)."""
    init_zenoh_logging()
    # A bad mesh configuration is refused before any file is made; then the recorder, before
    # the session: an unwritable path is one line (RecordingError), no mesh needed.
    mesh_opts = mesh if isinstance(mesh, MeshOptions) else options_from_args(mesh)
    build_config(mesh_opts)
    if opts.foxglove is not None:  # refused before anything starts: LiveAccessError, one line
        opts.live.check(opts.foxglove[0], secure_mesh(mesh_opts.config_file))
    recorder = None
    if opts.record or opts.foxglove:  # the live view serves the recorder's channels
        recorder = Recorder(
            opts.record,
            opts.fleet,
            metadata(opts),
            world=opts.world,
            split_size=opts.split_size,
            split_duration=opts.split_duration,
            overwrite=opts.overwrite,
        )
    try:
        session = open_when_reachable(mesh, stop, log.warning)
        if session is None:
            return 0
        with session:
            unsaved = _serve(session, opts, recorder, stop, ready)
    finally:
        if recorder is not None:
            recorder.close()
            if recorder.paths:
                log.info("recording finished: %s", " ".join(recorder.paths))
    if recorder is not None and recorder.lost_data:
        log.error("the recording lost data (%s): exiting 1", recorder.stats()["write_error"])
        return 1
    if unsaved:
        log.error("%d acknowledged records the ledger could not keep: exiting 1", unsaved)
        return 1
    return 0


def _serve(session: Any, opts: MainframeOptions, recorder: Any, stop: Any, ready: Callable[[], None] | None) -> int:
    """The node on an open session, with the recorder's subscriber and the live view;
    returns how many acknowledged records the ledger still could not keep."""
    subscriber = live = ros2 = None
    node = Mainframe(session, opts, recorder)
    try:
        if opts.ros2 is not None:
            try:
                ros2 = FleetRos2(session, opts.fleet, opts.ros2, opts.world)
            except Exception as exc:  # the ROS 2 view is a view: it never costs the fleet
                log.error("ROS 2 view not started: %s", exc)
        if recorder is not None:
            subscriber = RecordingSubscriber(session, recorder, opts.fleet)
        if opts.foxglove is not None and recorder is not None:
            try:
                live = LiveView(recorder, node, *opts.foxglove, access=opts.live)
            except Exception as exc:  # a taken port costs the live view, never the fleet
                log.error("foxglove live view not started on %s:%d: %s", *opts.foxglove, exc)
            else:
                calls = "calls with a token" if live.calls else "read-only"
                print(f"foxglove live view at {live.url}, {calls} (Foxglove: Open connection)", flush=True)

        def announce() -> None:
            current = f", recording {recorder.paths[-1]}" if recorder is not None and recorder.paths else ""
            log.info("mainframe for fleet %r up: ledger %s%s", opts.fleet, opts.db, current)
            print("mainframe ready", flush=True)
            if ready is not None:
                ready()

        node.run(stop, announce)
        log.info("mainframe stopping on %s", getattr(stop, "signal_name", None) or "request")
    finally:
        if ros2 is not None:
            ros2.close()
        if live is not None:
            live.close()
        node.close()
        if subscriber is not None:
            subscriber.close()
    return int(node.commits.backlog)


# ---- the process: `python -m qubot_fleet.nodes.mainframe` (or `qubot-fleet mainframe`) -------

FLAGS = {
    "split_size": "--split-size",
    "split_duration": "--split-duration",
    "assign_timeout_s": "--assign-timeout",
}


def options_from(args: argparse.Namespace) -> MainframeOptions:
    """The flags as MainframeOptions; a value the models refuse is a UsageError. The
    files' folders are checked here first, so the line names the flag."""
    output_folders(("--db", args.db), ("--record", args.record))
    try:
        dispatch = DispatcherConfig(
            max_attempts=args.max_attempts,
            bid_window_s=args.bid_window,
            progress_every_s=args.progress_deadline,
            batch_max=AUCTIONS[args.auction],
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        return MainframeOptions(
            fleet=args.fleet,
            db=args.db,
            record=args.record,
            world=world(args.map) if args.map else None,
            split_size=args.split_size,
            split_duration=args.split_duration,
            overwrite=args.overwrite,
            foxglove=args.foxglove,
            live=live_access(args),
            dispatch=dispatch,
            assign_timeout_s=args.assign_timeout,
            ros2=checked_ros2(args),
        )
    except ValidationError as exc:
        raise usage_error(exc, FLAGS) from None


def run(args: argparse.Namespace) -> int:
    opts = options_from(args)
    stop = StopFlag()
    try:
        return run_mainframe(opts, options_from_args(args), stop)
    except (LedgerError, RecordingError, LiveAccessError) as exc:
        raise UsageError(str(exc)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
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


def main(argv: list[str] | None = None) -> int:
    return run_main("mainframe", "the fleet's dispatcher, task ledger and recorder", add_arguments, run, argv)
