"""`qubot-fleet record`: a recorder process of its own, independent of the mainframe.

`python -m qubot_fleet.nodes.recorder` (or `qubot-fleet record`, which adds a progress
line): the flags at the bottom become RecordOptions, then `run_recorder`.

Why a separate process is useful: a fleet can be recorded from any host on the mesh,
and a replay can be recorded again to compare it with the original.
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.mesh.session import (
    MeshOptions,
    add_mesh_arguments,
    build_config,
    describe,
    open_when_reachable,
    options_from_args,
)
from qubot_fleet.nodes.entry import UsageError, run_main
from qubot_fleet.nodes.flags import (
    FORCE_HELP,
    add_live_arguments,
    address,
    checked_id,
    duration,
    live_access,
    new_files,
    size,
    world,
)
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
from qubot_fleet.nodes.live_access import LiveAccess, LiveAccessError, secure_mesh
from qubot_fleet.nodes.recorder.subscriber import RecordingSubscriber
from qubot_fleet.recording.live import start_live_server
from qubot_fleet.recording.recorder import Recorder
from qubot_fleet.recording.sdkfile import RecordingError

log = logging.getLogger("qubot_fleet.recorder")


@dataclass
class RecordOptions:
    out: str
    fleet: str = "default"
    split_size: int | None = None
    split_duration: float | None = None
    world: Any = None
    status_every: float = 10.0  # seconds between status lines in a log (not a terminal)
    extra: dict[str, str] = field(default_factory=dict)
    topics: list[str] | None = None  # regexes on the key; all when None
    exclude: list[str] | None = None
    overwrite: bool = False
    foxglove: tuple[str, int] | None = None  # serve the live view here (no services: no mainframe)
    live: LiveAccess = field(default_factory=LiveAccess)  # its exposure (nodes/live_access.py)


def run_recorder(
    mesh: MeshOptions,
    opts: RecordOptions,
    stop: StopFlag,
    on_stats: Callable[[dict[str, Any]], None] | None = None,
) -> int:
    """Record until `stop`; on_stats(the recorder's counters) twice a second."""
    init_zenoh_logging()
    metadata = {
        "config.source": "qubot-fleet record",
        "config.fleet": opts.fleet,
        "config.out": opts.out,
        "config.mesh": describe(mesh),
        "config.split_size": str(opts.split_size or ""),
        "config.split_duration": str(opts.split_duration or ""),
        **opts.extra,
    }
    build_config(mesh)  # a bad mesh configuration is refused before any file is made
    if opts.foxglove is not None:
        opts.live.check(opts.foxglove[0], secure_mesh(mesh.config_file))
    recorder = Recorder(
        opts.out,
        opts.fleet,
        metadata,
        world=opts.world,
        split_size=opts.split_size,
        split_duration=opts.split_duration,
        topics=opts.topics,
        exclude=opts.exclude,
        overwrite=opts.overwrite,
    )
    try:
        session = open_when_reachable(mesh, stop, log.warning)
        if session is None:
            return 0
        with session:
            sub = RecordingSubscriber(session, recorder, opts.fleet)
            live = None
            if opts.foxglove is not None:
                name = f"qubot-fleet record {opts.fleet}"
                live = start_live_server(recorder.context, name, *opts.foxglove, tls=opts.live.server_options())
                print(f"foxglove live view at {opts.live.scheme}://{opts.foxglove[0]}:{live.port}", flush=True)
            print(f"recorder ready {recorder.stats()['path']}", flush=True)
            try:
                while not stop.wait(0.5):
                    if on_stats is not None:
                        on_stats(recorder.stats())
            finally:
                if live is not None:
                    live.stop()
                sub.close()
    finally:
        recorder.close()
    s = recorder.stats()
    log.info("recorder stopping on %s", stop.signal_name or "request")
    print(
        f"recorder finished {' '.join(s['paths'])} messages={s['messages']} channels={s['channels']} "
        f"undecodable={s['undecodable']} files={s['files']}",
        flush=True,
    )
    if recorder.lost_data:
        log.error("recording lost data: %s", s["write_error"])
        return 1
    return 0


def stats_line(s: dict[str, Any]) -> str:
    """The recorder's counters in one line, for a status display."""
    return f"{s['path']}: {s['messages']} messages, {s['channels']} channels, {s['undecodable']} undecodable"


# ---- the process: `python -m qubot_fleet.nodes.recorder` (or `qubot-fleet record`) ----------


def options_from(args: argparse.Namespace) -> RecordOptions:
    """The flags as RecordOptions; a bad id, map, output file or live-view file is a UsageError."""
    checked_id(args.fleet, "fleet")
    out = args.out or time.strftime("qubot-fleet-%Y%m%d-%H%M%S.mcap", time.gmtime())
    new_files(args.force, ("--out", out))
    return RecordOptions(
        out=out,
        fleet=args.fleet,
        split_size=args.split_size,
        split_duration=args.split_duration,
        world=world(args.world, "--map") if args.world else None,
        topics=args.topics,
        exclude=args.exclude,
        overwrite=args.force,
        foxglove=args.foxglove,
        live=live_access(args),
    )


def run(
    args: argparse.Namespace, on_stats: Callable[[RecordOptions], Callable[[dict[str, Any]], None]] | None = None
) -> int:
    """Record as the flags say; `on_stats(opts)` gives the display of the counters, if any."""
    opts = options_from(args)
    stop = StopFlag()
    try:
        return run_recorder(options_from_args(args), opts, stop, on_stats=on_stats(opts) if on_stats else None)
    except (RecordingError, LiveAccessError) as exc:
        raise UsageError(str(exc)) from None
    except (OSError, ValueError) as exc:
        raise UsageError(f"cannot record to {opts.out}: {exc}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fleet", default="default", help="fleet to record (default: default)")
    parser.add_argument(
        "--out", "-o", default=None, metavar="FILE", help="output file (default: qubot-fleet-<UTC time>.mcap)"
    )
    parser.add_argument(
        "--split-size",
        type=size,
        default=None,
        metavar="SIZE",
        help="start a new numbered file after this size (e.g. 500M)",
    )
    parser.add_argument(
        "--split-duration",
        type=duration,
        default=None,
        metavar="DURATION",
        help="start a new numbered file after this long (e.g. 15m)",
    )
    parser.add_argument(
        "--map",
        "--world",
        dest="world",
        default=None,
        metavar="MAP",
        help="world map to attach and draw (shipped name or file; default: none); --world is the old name",
    )
    parser.add_argument(
        "--topics", nargs="+", default=None, metavar="REGEX", help="record only keys matching one of these"
    )
    parser.add_argument("--exclude", nargs="+", default=None, metavar="REGEX", help="never record keys matching these")
    parser.add_argument(
        "--force", "--overwrite", dest="force", action="store_true", help=FORCE_HELP + "; --overwrite is the old name"
    )
    parser.add_argument("--foxglove", type=address, default=None, metavar="[HOST:]PORT", help="also serve it live")
    add_live_arguments(parser, calls=False)
    add_mesh_arguments(parser)


def main(argv: list[str] | None = None) -> int:
    return run_main("recorder", "record a fleet's mesh to MCAP (Ctrl-C finishes the file)", add_arguments, run, argv)
