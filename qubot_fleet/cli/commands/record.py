"""`qubot-fleet record`: record a fleet's mesh traffic to MCAP, without a mainframe."""

from __future__ import annotations

import argparse
import time

COMMAND = ("record",)
HELP = "record everything on a fleet's mesh to an MCAP file (Ctrl-C finishes the file)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from qubot_fleet.cli.flags import FORCE_HELP, add_live_arguments, address, duration, size
    from qubot_fleet.mesh.session import add_mesh_arguments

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


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.flags import checked_id, live_access, new_files, world
    from qubot_fleet.mesh.session import options_from_args
    from qubot_fleet.nodes.lifecycle import StopFlag
    from qubot_fleet.nodes.live_access import LiveAccessError
    from qubot_fleet.nodes.recorder.node import RecordOptions, run_recorder, stats_line
    from qubot_fleet.recording.sdkfile import RecordingError

    checked_id(args.fleet, "fleet")
    out = args.out or time.strftime("qubot-fleet-%Y%m%d-%H%M%S.mcap", time.gmtime())
    new_files(args.force, ("--out", out))
    opts = RecordOptions(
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
    stop = StopFlag()
    try:
        with ui.progress(None, "recording", every=opts.status_every) as bar:
            return run_recorder(options_from_args(args), opts, stop, on_stats=lambda s: bar.show(stats_line(s)))
    except (RecordingError, LiveAccessError) as exc:
        raise CliError(str(exc)) from None
    except (OSError, ValueError) as exc:
        raise CliError(f"cannot record to {out}: {exc}") from None
