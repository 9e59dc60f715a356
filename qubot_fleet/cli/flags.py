"""Flag checks the commands share: a bad value is one line, exit code 2.

The flag types and the checks the node processes share live in `nodes/flags.py` (a
process parses its own flags); here are the commands' own: `require` checks what depends
on several flags or on ranges, after parsing, in the order given; the output-file rule.
"""

from __future__ import annotations

import argparse

from qubot_fleet.nodes.flags import (  # noqa: F401  (the commands' one import of the shared flags)
    FORCE_HELP,
    add_live_arguments,
    address,
    cell,
    checked_id,
    checked_ros2,
    duration,
    live_access,
    new_files,
    non_negative,
    not_existing,
    output_folders,
    positive,
    probability,
    size,
    world,
)


def require(*checks: tuple[bool, str]) -> None:
    """(condition, message) pairs: the first that does not hold is a CliError."""
    from qubot_fleet.cli import CliError

    for ok, message in checks:
        if not ok:
            raise CliError(message)


def needs(module: str, extra: str, what: str, wanted: object = True) -> None:
    """An optional package checked before any work (when `wanted`, e.g. --plot given):
    one CliError line naming the extra that brings it, never a traceback after the run."""
    from qubot_fleet.cli import CliError

    if not wanted:
        return
    import importlib

    try:
        importlib.import_module(module)
    except ImportError:
        raise CliError(f"{what} needs {module}: pip install 'qubot-fleet[{extra}]'") from None


def add_force(parser: argparse.ArgumentParser) -> None:
    """`--force`: the one switch that lets a command replace a file a user made."""
    parser.add_argument("--force", action="store_true", help=FORCE_HELP)
