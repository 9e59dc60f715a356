"""progress/: the one callback shape, and the terminal bar that implements it."""

from __future__ import annotations

from qubot_fleet.cli.ui import ProgressBar
from qubot_fleet.progress import Progress, status_line


class Recorder:
    def __init__(self) -> None:
        self.calls: list[tuple[int | None, int | None, str | None]] = []

    def __call__(self, done: int | None = None, total: int | None = None, *, text: str | None = None) -> None:
        self.calls.append((done, total, text))


def test_status_line_turns_words_into_progress_text() -> None:
    rec = Recorder()
    say = status_line(rec)
    say("starting 4 qubots")
    assert rec.calls == [(None, None, "starting 4 qubots")]
    status_line(None)("goes nowhere")  # no progress: nothing to call, nothing raised


def test_the_bar_is_a_progress_for_counts_text_or_both() -> None:
    bar = ProgressBar(None, "work", every=3600.0)
    p: Progress = bar
    p(3, 10)
    assert (bar.done, bar.total, bar.text) == (3, 10, "")
    p(text="pilot: qrl")
    assert (bar.done, bar.total, bar.text) == (3, 10, "pilot: qrl")
    p(7, text="study")
    assert bar.plain_line() == "work: 7/10 study"
