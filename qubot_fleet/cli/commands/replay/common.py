"""Shared by the `replay` commands (no COMMAND here, so it is not a command itself)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


def add_file_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="an MCAP recording (ours or any other)")


def note_skipped(rec: Any) -> None:
    """One line on stderr when reading left messages or chunks out (the count, per reason)."""
    from qubot_fleet.cli import ui

    line = rec.skipped_line()
    if line is not None:
        ui.line(f"note: {rec.path}: {line}", err=True)


@contextmanager
def cli_errors(path: str) -> Iterator[None]:
    """Every failure to read `path` is one line and exit code 2; a closed pipe ends quietly."""
    from qubot_fleet.cli import CliError
    from qubot_fleet.recording.reader import ReplayError, reading

    try:
        with reading(path):
            yield
    except ReplayError as exc:
        raise CliError(str(exc)) from None
    except BrokenPipeError:  # `replay cat ... | head`: the reader has gone, so do we
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        raise SystemExit(0) from None
