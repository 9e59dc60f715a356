"""The mainframe as a process: a session, the recorder when asked, the node, a clean stop.

`qubot-fleet mainframe` calls `run_mainframe`; so can a program that wants a mainframe of
its own (in its own process: never fork one that holds a zenoh session).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from qubot_fleet import __version__
from qubot_fleet.contract import messages as m
from qubot_fleet.nodes.mainframe.node import Mainframe, MainframeOptions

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
    from qubot_fleet.mesh.session import MeshOptions, build_config, open_when_reachable, options_from_args
    from qubot_fleet.nodes.lifecycle import init_zenoh_logging
    from qubot_fleet.nodes.live_access import secure_mesh

    init_zenoh_logging()
    # A bad mesh configuration is refused before any file is made; then the recorder, before
    # the session: an unwritable path is one line (RecordingError), no mesh needed.
    mesh_opts = mesh if isinstance(mesh, MeshOptions) else options_from_args(mesh)
    build_config(mesh_opts)
    if opts.foxglove is not None:  # refused before anything starts: LiveAccessError, one line
        opts.live.check(opts.foxglove[0], secure_mesh(mesh_opts.config_file))
    recorder = None
    if opts.record or opts.foxglove:  # the live view serves the recorder's channels
        from qubot_fleet.nodes.recorder import Recorder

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
            from qubot_fleet.nodes.ros2_bridge import FleetRos2

            try:
                ros2 = FleetRos2(session, opts.fleet, opts.ros2, opts.world)
            except Exception as exc:  # the ROS 2 view is a view: it never costs the fleet
                log.error("ROS 2 view not started: %s", exc)
        if recorder is not None:
            from qubot_fleet.nodes.recorder import RecordingSubscriber

            subscriber = RecordingSubscriber(session, recorder, opts.fleet)
        if opts.foxglove is not None and recorder is not None:
            from qubot_fleet.nodes.mainframe.live import LiveView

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
