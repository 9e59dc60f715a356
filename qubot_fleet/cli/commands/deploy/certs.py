"""`qubot-fleet deploy certs`: a fleet CA and one certificate (+ password) per process."""

from __future__ import annotations

import argparse

COMMAND = ("deploy", "certs")
HELP = "make a CA and per-process TLS certificates and zenoh passwords for a fleet"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="certificate folder (default: the manifest's security.certs, else ./certs)",
    )
    parser.add_argument(
        "--manifest", default=None, metavar="FILE", help="take routers, qubots and host addresses from a fleet manifest"
    )
    parser.add_argument("--qubots", nargs="*", default=[], metavar="ID", help="qubot ids, e.g. q01 q02")
    parser.add_argument(
        "--routers", nargs="*", default=None, metavar="NAME", help="router certificate names (default: router)"
    )
    parser.add_argument(
        "--san",
        action="append",
        default=[],
        metavar="NAME=HOST[,HOST]",
        help="extra DNS names/IPs in NAME's certificate, e.g. router=192.0.2.10 (repeatable)",
    )
    parser.add_argument("--days", type=int, default=825, help="certificate lifetime in days (default: 825)")
    parser.add_argument("--no-passwords", action="store_true", help="make no zenoh user/password files")


def run(args: argparse.Namespace) -> int:
    from qubot_fleet.cli import CliError, ui
    from qubot_fleet.cli.flags import needs
    from qubot_fleet.deployment.deploy import cert_plan
    from qubot_fleet.deployment.security import make_certs

    needs("cryptography", "deploy", "deploy certs")

    if args.days < 1:
        raise CliError(f"--days must be at least 1, not {args.days}")
    out = args.out
    try:
        names, hosts, out = cert_plan(args.manifest, args.out, args.routers, args.qubots, args.san)
        written = make_certs(out, names, hosts=hosts, days=args.days, passwords=not args.no_passwords)
    except OSError as exc:
        raise CliError(f"cannot write {exc.filename or out}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a bad manifest, id, --san or certificate folder
        raise CliError(str(exc)) from None
    for path in written:
        ui.line(str(path))
    ui.line(f"{len(names)} certificates in {out} (CA key: {out / 'ca.key'}; keep it off the fleet hosts)")
    return 0
