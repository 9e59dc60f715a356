"""What `mesh list`, `echo` and `hz` share: their flags and the session they open."""

from __future__ import annotations

import argparse
from typing import Any


def add_watch_arguments(parser: argparse.ArgumentParser, keyexpr_default: str | None, duration: float | None) -> None:
    from qubot_fleet.cli.flags import positive
    from qubot_fleet.mesh.session import add_mesh_arguments

    if keyexpr_default is None:
        parser.add_argument("keyexpr", metavar="KEYEXPR", help="zenoh key expression, e.g. 'qf/default/qubot/*/state'")
    else:
        parser.add_argument(
            "keyexpr", nargs="?", default=keyexpr_default, metavar="KEYEXPR", help=f"default: {keyexpr_default}"
        )
    default = "until Ctrl-C" if duration is None else f"{duration:g}"
    parser.add_argument(
        "--duration", type=positive, default=duration, metavar="S", help=f"watch this long (default: {default})"
    )
    parser.add_argument("--json", action="store_true", help="print JSON (one object per line)")
    parser.set_defaults(fleet="default", timeout=3.0)
    add_mesh_arguments(parser, default_mode="client")


def client(args: argparse.Namespace) -> Any:
    """The session (FleetClient's, so a mesh that cannot be joined is one line)."""
    from qubot_fleet.cli import CliError
    from qubot_fleet.cli.client import FleetClient
    from qubot_fleet.mesh.session import MeshConfigError, build_config, options_from_args

    try:  # the mesh flags first, as every command checks them: a bad config file is one line
        build_config(options_from_args(args))
    except MeshConfigError as exc:
        raise CliError(str(exc)) from None
    if not args.keyexpr or args.keyexpr.strip() != args.keyexpr:
        raise CliError(f"not a key expression: {args.keyexpr!r}")
    try:
        import zenoh

        zenoh.KeyExpr(args.keyexpr)
    except Exception as exc:
        raise CliError(f"not a key expression: {args.keyexpr!r} ({str(exc).splitlines()[0]})") from None
    return FleetClient(args)
