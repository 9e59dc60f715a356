"""`qubot-fleet deploy configs`: render the zenoh configs (router + processes) of one host."""

from __future__ import annotations

import argparse
from pathlib import Path

COMMAND = ("deploy", "configs")
HELP = "write the TLS/password/access-control zenoh configs for a host's router and processes"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--manifest", default=None, metavar="FILE", help="fleet manifest (hosts, qubots, certs)")
    parser.add_argument("--host", default=None, help="the manifest host to render (default: the only one)")
    parser.add_argument("--certs", default=None, metavar="DIR", help="certificate folder (default: the manifest's)")
    parser.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="where to write *.json5 (default: the manifest's security.configs, else --certs)",
    )
    parser.add_argument("--fleet", default="default", help="fleet name without a manifest (default: default)")
    parser.add_argument("--qubots", nargs="*", default=[], metavar="ID", help="qubot ids without a manifest")
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="router listen endpoint without a manifest (default: tls/127.0.0.1:7447)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="other routers to dial, without a manifest (repeatable)",
    )
    parser.add_argument("--no-tls", action="store_true", help="no TLS (passwords and access control only)")
    parser.add_argument("--no-passwords", action="store_true", help="no zenoh user/password")
    parser.add_argument("--no-acl", action="store_true", help="no access-control policy in the router")
    parser.add_argument(
        "--templates",
        action="store_true",
        help="write the example configs (placeholder paths and passwords) to --out and stop",
    )
    parser.add_argument(
        "--cli-read-only",
        action="store_true",
        help="the CLI may only query the mainframe (no `status`/`task watch` subscriptions)",
    )


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.deployment import deploy

    flags = {"tls": not args.no_tls, "usrpwd": not args.no_passwords, "acl": not args.no_acl}
    try:
        if args.templates:
            if not args.out:
                raise CliError("--templates needs --out DIR")
            written = deploy.write_templates(Path(args.out))
        else:
            if args.manifest:
                plan = deploy.config_plan_from_manifest(args.manifest, args.host, args.certs, args.out, **flags)
            else:
                plan = deploy.config_plan_from_flags(
                    args.certs, args.out, args.fleet, args.qubots, args.listen, args.connect, **flags
                )
            plan.cli_can_watch = not args.cli_read_only
            written = deploy.write_configs(plan)
    except OSError as exc:
        raise CliError(f"cannot write {exc.filename or args.out}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a bad manifest, host, id or certificate folder
        raise CliError(str(exc)) from None
    for path in written:
        ui.line(str(path))
    return 0
