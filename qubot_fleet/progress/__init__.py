"""The one shape in which long work reports how far it is.

Why a layer of its own (and not cli/ui): the work is pure code (learning, experiments,
benches) that must not import the terminal; the terminal's bar (`cli.ui.ProgressBar`)
is one implementation, a test's list.append-like recorder another. Every long-running
function takes `progress: Progress | None` and calls it with counts, a line of text
about what runs now, or both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

__all__ = ["Progress", "status_line"]


class Progress(Protocol):
    """`progress(done, total)`, `progress(text="pilot: qrl")`, or both at once; `total`
    may be left out when it has not changed (or is not known)."""

    def __call__(self, done: int | None = None, total: int | None = None, *, text: str | None = None) -> None: ...


def status_line(progress: Progress | None) -> Callable[[str], None]:
    """A `say(text)` for work that reports only in words (a bench's phases): each line
    becomes `progress(text=...)`; without a progress, lines go nowhere."""
    if progress is None:
        return lambda _text: None
    sink = progress
    return lambda text: sink(text=text)
