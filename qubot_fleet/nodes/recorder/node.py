"""`qubot-fleet record`: a recorder process of its own, independent of the mainframe.

Why a separate process is useful: a fleet can be recorded from any host on the mesh,
and a replay can be recorded again to compare it with the original.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.mesh.session import MeshOptions, build_config, describe, open_when_reachable
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
from qubot_fleet.nodes.live_access import LiveAccess, secure_mesh
from qubot_fleet.nodes.recorder.subscriber import RecordingSubscriber
from qubot_fleet.recording.recorder import Recorder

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
                from qubot_fleet.recording.live import start_live_server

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
