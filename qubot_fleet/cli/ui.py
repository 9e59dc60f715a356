"""The one terminal UI: every table, progress bar and line the commands print.

Why one module: a person at a terminal gets rich's tables and live progress bars; a
pipe, a log file or a test gets the plain text the commands always printed
(whitespace-aligned or Markdown tables, a progress line every few seconds), so scripts
that parse the output and logs that keep it read the same. Which of the two is decided
per stream, at each call (`sys.stdout` may be redirected in between). Results go to
stdout, progress and commentary to stderr.

Core modules never import this: they take a `qubot_fleet.progress.Progress` (which the
bar here is) and return rows; the command renders them here.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TextIO

if TYPE_CHECKING:
    from rich.console import Console

    from qubot_fleet.progress import Progress

__all__ = [
    "Column",
    "ProgressBar",
    "cell",
    "clear_screen",
    "console",
    "is_terminal",
    "line",
    "progress",
    "render_table",
    "right",
    "table",
]

PLAIN_EVERY_S = 5.0  # a progress line at most this often when the stream is not a terminal


@dataclass(frozen=True)
class Column:
    """A table column: its header, how its cells align, and the least width in plain text
    (so a fixed layout stays fixed when every value happens to be short)."""

    header: str
    align: Literal["left", "right"] = "left"
    width: int = 0


def right(header: str, width: int = 0) -> Column:
    """A right-aligned column (numbers)."""
    return Column(header, "right", width)


def is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed file
        return False


def console(err: bool = False) -> Console:
    """A rich Console on the current stdout (or stderr)."""
    from rich.console import Console

    return Console(file=sys.stderr if err else sys.stdout, highlight=False)


def cell(value: object) -> str:
    """How a value looks in a table: floats to 3 significant digits (thousands with
    separators), nan as '-', everything else as str()."""
    if isinstance(value, float):
        if value != value:
            return "-"
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:,.0f}"
    return str(value)


def _columns(columns: Sequence[str | Column]) -> list[Column]:
    return [c if isinstance(c, Column) else Column(c) for c in columns]


def render_table(
    columns: Sequence[str | Column],
    rows: Iterable[Sequence[object]],
    *,
    markdown: bool = False,
    rule: bool = False,
    indent: int = 0,
    header: bool = True,
) -> str:
    """The plain-text table: columns two spaces apart, each cell aligned as its column
    says, no trailing spaces; or, with `markdown`, a pipe table (valid Markdown, for the
    README). `rule` draws dashes under the header."""
    cols = _columns(columns)
    body = [[cell(v) for v in row] for row in rows]
    heads = [c.header for c in cols]
    everything = [heads, *body] if header else body
    widths = [max([c.width, *(len(r[i]) for r in everything)]) for i, c in enumerate(cols)]
    if markdown:
        lines = ["| " + " | ".join(v.ljust(w) for v, w in zip(r, widths)) + " |" for r in everything]
        if header:
            lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
        return "\n".join(lines)
    pad = " " * indent

    def fmt(r: Sequence[str]) -> str:
        return (
            pad + "  ".join(v.rjust(w) if c.align == "right" else v.ljust(w) for v, w, c in zip(r, widths, cols))
        ).rstrip()

    lines = [fmt(r) for r in everything]
    if header and rule:
        lines.insert(1, pad + "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def table(
    columns: Sequence[str | Column],
    rows: Iterable[Sequence[object]],
    *,
    title: str | None = None,
    markdown: bool = False,
    rule: bool = False,
    indent: int = 0,
    header: bool = True,
) -> None:
    """Print a table on stdout: rich's Table on a terminal, else `render_table`'s text
    (after the title as a line of its own)."""
    rows = list(rows)
    if not is_terminal(sys.stdout):
        text = render_table(columns, rows, markdown=markdown, rule=rule, indent=indent, header=header)
        line(text if title is None else f"{title}\n{text}")
        return
    from rich import box
    from rich.padding import Padding
    from rich.table import Table
    from rich.text import Text

    t = Table(title=Text(title) if title else None, title_justify="left", box=box.SIMPLE_HEAD, show_header=header)
    for c in _columns(columns):
        t.add_column(Text(c.header), justify=c.align, min_width=c.width or None, overflow="fold")
    for row in rows:
        t.add_row(*(Text(cell(v)) for v in row))
    console().print(Padding(t, (0, 0, 0, indent)) if indent else t)


def line(text: str = "", *, err: bool = False) -> None:
    """One line of text on stdout (results) or stderr (commentary), flushed; never read
    as markup, so `[8, 8]` prints as itself."""
    stream = sys.stderr if err else sys.stdout
    stream.write(text + "\n")
    stream.flush()


def clear_screen() -> None:
    """Clear a terminal before a redraw (`status --watch`); nothing on a pipe."""
    if is_terminal(sys.stdout):
        console().clear()


class ProgressBar:
    """The handle `progress()` yields: a `qubot_fleet.progress.Progress`, so it is what
    every core's `progress` takes; also `bar.update(done, text=...)`, `bar.advance()`."""

    def __init__(self, total: int | None, description: str, every: float) -> None:
        self.total = total
        self.description = description
        self.done = 0
        self.text = ""
        self._every = every
        self._last_write = time.monotonic()  # a bar done within `every` writes one line, its last
        self._written: str | None = None
        self._touched = False
        self._rich: Any = None  # rich.progress.Progress on a terminal
        self._task: Any = None

    def __call__(self, done: int | None = None, total: int | None = None, *, text: str | None = None) -> None:
        if total is not None:
            self.total = total
        self.update(done, text=text)

    def forced(self) -> Progress:
        """This bar as a Progress that writes every update (a bench's few phases, each
        worth its own line in a log)."""

        def each(done: int | None = None, total: int | None = None, *, text: str | None = None) -> None:
            if total is not None:
                self.total = total
            self.update(done, text=text, force=True)

        return each

    def advance(self, n: int = 1) -> None:
        self.update(self.done + n)

    def show(self, text: str) -> None:
        """What runs now, in words (the same as `bar(text=...)`)."""
        self.update(text=text)

    def update(self, done: int | None = None, *, text: str | None = None, force: bool = False) -> None:
        """New figures: `done` of `total` and/or a line of `text` about what runs now;
        `force` writes a plain line even inside the `every` window."""
        self._touched = True
        if done is not None:
            self.done = done
        if text is not None:
            self.text = text
        if self._rich is not None:
            self._rich.update(self._task, completed=self.done, total=self.total, text=self.text)
            return
        now = time.monotonic()
        if force or now - self._last_write >= self._every:
            self._write_plain(now)

    def plain_line(self) -> str:
        counts = f"{self.done}/{self.total}" if self.total is not None else ""
        rest = " ".join(x for x in (counts, self.text) if x)
        return f"{self.description}: {rest}" if rest else self.description

    def _write_plain(self, now: float) -> None:
        text = self.plain_line()
        if text != self._written:
            line(text, err=True)
            self._written = text
        self._last_write = now

    def _close(self) -> None:
        if self._rich is None and self._touched:  # the last figures, once
            self._write_plain(time.monotonic())


@contextmanager
def progress(total: int | None, description: str, *, every: float = PLAIN_EVERY_S) -> Iterator[ProgressBar]:
    """A progress bar on stderr for the `with` block: rich's live bar on a terminal (a
    spinner and the text when `total` is None); otherwise a plain line
    `description: done/total text` at most every `every` seconds, and the last one (so a
    short job leaves one line in a log, a long one a line every `every` seconds)."""
    bar = ProgressBar(total, description, every)
    if not is_terminal(sys.stderr):
        try:
            yield bar
        finally:
            bar._close()
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    columns: list[Any] = [SpinnerColumn(), TextColumn("{task.description}", markup=False)]
    if total is not None:
        columns += [BarColumn(), MofNCompleteColumn()]
    columns += [TimeElapsedColumn(), TextColumn("{task.fields[text]}", markup=False)]
    with Progress(*columns, console=console(err=True)) as rich_progress:
        bar._rich = rich_progress
        bar._task = rich_progress.add_task(description, total=total, text="")
        yield bar
