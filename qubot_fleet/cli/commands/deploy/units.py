"""`qubot-fleet deploy units`: the systemd environment files of one host, from the manifest
(`deployment.deploy.write_units`): /etc/qubot-fleet/fleet.env and qubot-<id>.env."""

from __future__ import annotations

import argparse
from pathlib import Path

COMMAND = ("deploy", "units")
HELP = "write the systemd env files (fleet.env, qubot-<id>.env) of one manifest host"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--manifest", required=True, metavar="FILE", help="fleet manifest")
    parser.add_argument("--host", default=None, help="the host to write for (default: the only one)")
    parser.add_argument(
        "--out", default="/etc/qubot-fleet", metavar="DIR", help="target folder (default: /etc/qubot-fleet)"
    )
    parser.add_argument(
        "--configs",
        default=None,
        metavar="DIR",
        help="where the zenoh configs are on the host (default: the manifest's)",
    )


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.deployment.deploy import write_units

    try:
        written, units = write_units(args.manifest, args.host, Path(args.out), args.configs)
    except OSError as exc:
        raise CliError(f"cannot write {exc.filename or args.out}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a bad manifest or host, an argument systemd cannot carry
        raise CliError(str(exc)) from None
    for p in written:
        ui.line(str(p))
    ui.line("then: systemctl enable --now " + " ".join(units))
    return 0
