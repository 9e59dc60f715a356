"""Flag types and checks of the node processes (and of every command that shares them).

The types are argparse's (`type=size`): a bad value is argparse's one line. The checks
read what a flag names (an id, a map, a token file, a folder) and raise UsageError.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from qubot_fleet.contract.keys import BadKey, check_id
from qubot_fleet.nodes.entry import UsageError
from qubot_fleet.nodes.live_access import LiveAccess, LiveAccessError, read_tls, read_token
from qubot_fleet.ros2.flags import ros2_options
from qubot_fleet.ros2.graph import Ros2Options
from qubot_fleet.ros2.messages import missing
from qubot_fleet.world.grid import World, load_world

_SIZE_UNITS = {"": 1, "b": 1, "k": 1 << 10, "kb": 1 << 10, "kib": 1 << 10, "m": 1 << 20, "mb": 1 << 20, "mib": 1 << 20}
_SIZE_UNITS |= {"g": 1 << 30, "gb": 1 << 30, "gib": 1 << 30}
_DURATION_UNITS = {"": 1, "s": 1, "m": 60, "h": 3600}


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def positive(text: str) -> float:
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def non_negative(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text!r}")
    return value


def probability(text: str) -> float:
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a probability in [0, 1], got {value:g}")
    return value


def size(text: str) -> int:
    """`500M`, `2GiB`, `1048576` -> bytes (k, M, G are powers of 1024)."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([a-zA-Z]*)\s*", text)
    if not match or match.group(2).lower() not in _SIZE_UNITS:
        raise argparse.ArgumentTypeError(f"invalid size {text!r} (e.g. 500M, 2G, 1048576)")
    return int(float(match.group(1)) * _SIZE_UNITS[match.group(2).lower()])


def duration(text: str) -> float:
    """`90`, `90s`, `15m`, `2h` -> seconds, more than zero."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smh]?)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"invalid duration {text!r} (e.g. 90, 90s, 15m, 2h)")
    value = float(match.group(1)) * _DURATION_UNITS[match.group(2)]
    if value <= 0:
        raise argparse.ArgumentTypeError(f"duration must be positive, got {text!r}")
    return value


def address(text: str) -> tuple[str, int]:
    """`[HOST:]PORT` -> (host, port); the host defaults to 127.0.0.1, never every interface unasked."""
    host, _, port = str(text).rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"invalid address {text!r} (e.g. 8765, 127.0.0.1:8765)")
    return host or "127.0.0.1", int(port)


def cell(text: str) -> tuple[int, int]:
    """`ROW,COL` -> (row, col), both non-negative."""
    try:
        r, c = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROW,COL (e.g. 4,4), got {text!r}") from None
    if r < 0 or c < 0:
        raise argparse.ArgumentTypeError(f"cells are 0-based and non-negative, got {text!r}")
    return (r, c)


def checked_id(value: str, what: str) -> str:
    """A fleet, qubot or task id as the contract allows it, or a UsageError naming it."""
    try:
        return check_id(value, what)
    except BadKey as exc:
        raise UsageError(str(exc)) from None


def world(name: str, flag: str = "--map") -> World:
    """The shipped world or map file `name`, loaded; a bad one is a UsageError naming the flag."""
    try:
        return load_world(name)
    except (ValueError, OSError) as exc:
        raise UsageError(f"{flag} {name}: {exc}") from None


def output_folders(*flags: tuple[str, str | None]) -> None:
    """Each (flag, path) given names a file in a folder that exists: found out before a
    long run, not after it."""
    for flag, value in flags:
        if value is not None and not Path(value).resolve().parent.is_dir():
            raise UsageError(f"{flag}: folder {Path(value).resolve().parent} does not exist")


FORCE_HELP = "replace output files that exist (without it a command refuses before any work)"


def new_files(force: bool, *flags: tuple[str, str | None]) -> None:
    """The one output-file rule: each (flag, path) given names a file in a folder that
    exists, and a file that exists is refused unless `force`, in one line, before any
    work (a user's file is never overwritten unasked, and never found out after a run)."""
    output_folders(*flags)
    not_existing(force, *flags)


def not_existing(force: bool, *flags: tuple[str, str | None]) -> None:
    """The refusal half of `new_files`, for a command that makes the output's folder itself
    (a folder given as the file is left to the command, which says what it wants instead)."""
    given = [(flag, Path(value)) for flag, value in flags if value is not None]
    for flag, path in given:  # a device or a pipe: no file to keep or replace
        if path.exists() and not path.is_dir() and not path.is_file():
            raise UsageError(f"{flag} {path}: not a regular file (a device or a pipe); give a file's path")
    for flag, path in given:
        if not force and path.exists() and not path.is_dir():
            raise UsageError(f"{flag} {path} exists: not overwriting it (--force replaces it)")


def checked_ros2(args: argparse.Namespace) -> Ros2Options | None:
    """The ROS 2 options of `--ros2` (None when off), checked before anything starts: a
    bad domain or a missing `rosbags` is one line."""
    try:
        domain = ros2_options(args)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if domain is not None and (reason := missing()) is not None:
        raise UsageError(f"--ros2: {reason}")
    return domain


def add_live_arguments(parser: argparse.ArgumentParser, calls: bool) -> None:
    """The live view's exposure flags (`mainframe`, `record`): nodes/live_access.py's rules."""
    g = parser.add_argument_group("Foxglove live view (read-only unless calls are enabled)")
    if calls:
        g.add_argument(
            "--foxglove-token-file",
            metavar="FILE",
            help="enable submit/cancel/retry calls for requests carrying this owner-only file's token",
        )
    g.add_argument("--foxglove-tls", nargs=2, metavar=("CERT", "KEY"), help="serve wss:// with this PEM pair")
    g.add_argument(
        "--foxglove-open-view",
        action="store_true",
        help="on a secure mesh: accept that anyone reaching the port may watch (the server cannot authenticate)",
    )


def live_access(args: argparse.Namespace) -> LiveAccess:
    """The LiveAccess the flags ask for (UsageError on a bad token file or TLS pair)."""
    try:
        token_file = getattr(args, "foxglove_token_file", None)
        token = read_token(token_file) if token_file else None
        cert, key = read_tls(*args.foxglove_tls) if args.foxglove_tls else (None, None)
    except LiveAccessError as exc:
        raise UsageError(str(exc)) from None
    return LiveAccess(token=token, tls_cert=cert, tls_key=key, open_view=args.foxglove_open_view)
