"""How a node process starts: its own argparse, a bad option in one line, exit code 2.

Each process module (`nodes/qubot.py`, `nodes/mainframe/`, `nodes/qnet.py`,
`nodes/router.py`, `nodes/recorder/`) has `main(argv)` and its flags at the bottom, as
zenoh's examples do, so `python -m qubot_fleet.nodes.<x>` boots it without the command
tree; `qubot-fleet <x>` builds the same parser through the same `add_arguments`.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from pydantic import ValidationError

from qubot_fleet.mesh.session import MeshConfigError

LEVELS = ["debug", "info", "warning", "error"]

# a value that starts with a minus sign: -1,-1 (a cell), -0.8j (an amplitude), -3e-2
_NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?j?(,-?\d+)*$")


class UsageError(Exception):
    """A bad option or file named by the user: one line on stderr, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument as one line, exit code 2, and reads a value
    that starts with a minus sign as a value, not an option: `--goal -1,-1` (a cell, then
    refused as off the map in words) and `--state 0.6 -0.8j` (an amplitude) need no `=`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def usage_error(exc: ValidationError, flags: Mapping[str, str]) -> UsageError:
    """The first thing an options model refused, in one line. A range (pydantic's own
    check) is said with the flag that set it and the value given; a validator's
    ValueError already says what was wrong in words, and is kept as it is."""
    err = exc.errors()[0]
    if err["type"] == "value_error":
        return UsageError(str(err["ctx"]["error"]) if "ctx" in err else str(err["msg"]))
    field = str(err["loc"][0]) if err["loc"] else ""
    text = str(err["msg"]).removeprefix("Input ")
    return UsageError(f"{flags.get(field, field)} {text}, got {err.get('input')!r}")


def run_main(
    prog: str,
    description: str,
    add_arguments: Callable[[argparse.ArgumentParser], None],
    run: Callable[[argparse.Namespace], int],
    argv: Sequence[str] | None,
) -> int:
    """Parse `argv` (default: sys.argv[1:]), set up stderr logging, run; a UsageError or a
    bad mesh config file is one line and exit code 2."""
    parser = OneLineParser(prog=prog, description=description)
    parser.add_argument("--log-level", default="info", choices=LEVELS, help="stderr log level (one line per event)")
    add_arguments(parser)
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper()),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return int(run(args) or 0)
    except (UsageError, MeshConfigError) as exc:
        sys.stderr.write(f"{prog}: error: {exc}\n")
        return 2
