"""The `qubot-fleet` command line.

Every subcommand is one module in `qubot_fleet.cli.commands`, nested as the command tree
is (`commands/task/submit.py` is `qubot-fleet task submit`), found at start-up, so
adding a command never means editing a central list. A module declares

    COMMAND = ("experiment", "qrl")     # its path under `qubot-fleet`
    HELP = "one line for --help"
    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int: ...

and keeps heavy imports (zenoh, matplotlib) inside `run`, so `--help` stays fast.
Bad arguments and `CliError` (a `nodes.entry.UsageError`) end in one line on stderr and
exit code 2. A node's command (`qubot`, `mainframe`, `qnet`, `router`, `record`) takes
its flags and its run from the node module, which is also a program of its own.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import pkgutil
import re
import sys
from collections.abc import Sequence
from types import ModuleType

from qubot_fleet import __version__
from qubot_fleet.mesh.session import MeshConfigError
from qubot_fleet.nodes.entry import LEVELS, OneLineParser, UsageError

_GROUPS = {
    "task": "submit, list, show, cancel and watch tasks (a client of the mainframe)",
    "replay": "read, analyse, export, plot, recover and play back MCAP recordings",
    "experiment": "the paper's experiments: Table 1, Fig. 4, CHSH, QKD, teleportation, cooperation",
    "bench": "benchmarks, each beside a yardstick measured in the same run",
    "quantum": "the quantum core's tools (OpenQASM export)",
    "deploy": "certificates, zenoh configs and systemd units for a secure multi-host fleet",
    "protocols": "the wire contract for outsiders (JSON Schemas, key table)",
    "mesh": "the live mesh as `ros2 topic` shows it: keys, kinds, rates, tokens, decoded samples",
}


class CliError(UsageError):
    """A user-facing failure: printed as one line, exit code 2."""


_Parser = OneLineParser


def _command_modules(only: str | None = None) -> list[ModuleType]:
    """Every command module, or with `only` just that top-level command's module when it
    is one: a process started as `qubot-fleet qubot` then imports the qubot's command and
    no other's (256 qubots on 2 cores: each import of every command is 1.5 MB and 0.3 s
    of CPU per process, see docs/performance.md)."""
    from qubot_fleet.cli import commands

    if only is not None and re.fullmatch(r"[a-z][a-z_]*", only):
        name = f"{commands.__name__}.{only}"
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations is None:  # a module, not a group
            module = importlib.import_module(name)
            if tuple(getattr(module, "COMMAND", ())) == (only,):
                return [module]
    found = []
    for info in pkgutil.walk_packages(commands.__path__, prefix=f"{commands.__name__}."):
        module = importlib.import_module(info.name)
        if hasattr(module, "COMMAND"):
            found.append(module)
    return sorted(found, key=lambda m: m.COMMAND)


def _first_command(argv: Sequence[str]) -> str | None:
    """The first word of a command line that is not an option (nor --log-level's value)."""
    words = iter(argv)
    for word in words:
        if word == "--log-level":
            next(words, None)
        elif not word.startswith("-"):
            return word
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The whole command tree; with `argv`, only the branch it names when that is one command."""
    parser = _Parser(prog="qubot-fleet", description="Quantum robot fleet on a zenoh mesh.")
    parser.add_argument("--version", action="version", version=f"qubot-fleet {__version__}")
    parser.add_argument(
        "--log-level",
        default="info",
        choices=LEVELS,
        help="stderr log level (one line per event)",
    )
    groups: dict[tuple[str, ...], argparse._SubParsersAction] = {}
    groups[()] = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in _command_modules(None if argv is None else _first_command(argv)):
        path: tuple[str, ...] = tuple(module.COMMAND)
        for depth in range(1, len(path)):
            prefix = path[:depth]
            if prefix not in groups:
                text = _GROUPS.get(prefix[-1], f"{prefix[-1]} commands")
                group = groups[prefix[:-1]].add_parser(prefix[-1], help=text, description=text)
                groups[prefix] = group.add_subparsers(dest=f"sub_{depth}", metavar="COMMAND", parser_class=_Parser)
                group.set_defaults(_group=group)
        sub = groups[path[:-1]].add_parser(path[-1], help=module.HELP, description=module.HELP)
        sub.add_argument("--log-level", default=argparse.SUPPRESS, choices=LEVELS, help=argparse.SUPPRESS)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(words)
    args = parser.parse_args(words)
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper()),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    run = getattr(args, "_run", None)
    if run is None:
        (getattr(args, "_group", None) or parser).print_help(sys.stderr)
        return 2
    try:
        return int(run(args) or 0)
    except (UsageError, MeshConfigError) as exc:  # anything else is a bug: its traceback shows
        sys.stderr.write(f"qubot-fleet: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 130
