"""A progress line for long benchmarks: `\\r` updates on a terminal, periodic lines otherwise.

Why both: a person at a terminal wants one live line; a log file (CI, `tee`) wants a
line every few seconds, not thousands of carriage returns.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """`update(text)` as often as you like; it writes at most every `every` seconds when not a tty."""

    def __init__(self, label: str, stream: TextIO | None = None, every: float = 2.0) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every
        self._last = 0.0
        self._shown = False

    def update(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        line = f"{self.label}: {text}"
        if self.tty:
            self.stream.write("\r" + line + "\033[K")
            self._shown = True
        elif force or now - self._last >= self.every:
            self.stream.write(line + "\n")
            self._last = now
        else:
            return
        self.stream.flush()

    def done(self, text: str | None = None) -> None:
        if text is not None:
            self.update(text, force=True)
        if self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()
        self._shown = False


def say(text: str) -> None:
    """A line of commentary on stderr (results go to stdout)."""
    sys.stderr.write(text + "\n")
    sys.stderr.flush()
