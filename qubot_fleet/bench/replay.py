"""`bench replay`: how fast our reader streams a file, against a bare `mcap` reader loop.

Why this baseline: the bare loop (`for _ in make_reader(f).iter_messages()`, log-time
order, as ours) is what any reader of the file must at least do, so the ratio says what
our reader adds or saves. The same loop in file order is shown too, for reference.
Measured in one run on the same file, best of `repeat` rounds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from mcap.reader import make_reader

from qubot_fleet.progress import Progress
from qubot_fleet.recording.reader import Recording


@dataclass
class Run:
    name: str
    messages: int
    seconds: float

    def rate(self) -> float:
        return self.messages / self.seconds if self.seconds > 0 else float("inf")


def _bare(path: str) -> int:
    n = 0
    with open(path, "rb") as f:
        for _ in make_reader(f).iter_messages(log_time_order=True):
            n += 1
    return n


def _bare_file_order(path: str) -> int:
    n = 0
    with open(path, "rb") as f:
        for _ in make_reader(f).iter_messages(log_time_order=False):
            n += 1
    return n


def _ours(path: str) -> int:
    n = 0
    with Recording(path) as rec:
        for _ in rec.messages():
            n += 1
    return n


def _ours_decoded(path: str) -> int:
    n = 0
    with Recording(path) as rec:
        for item in rec.messages():
            item.decoded()
            n += 1
    return n


def _scanner(path: str) -> int:
    n = 0
    with Recording(path) as rec:
        for _ in rec._scanned_messages(None, None, None, True):
            n += 1
    return n


CASES: list[tuple[str, Callable[[str], int]]] = [
    ("bare mcap reader (baseline)", _bare),
    ("bare mcap reader, file order", _bare_file_order),
    ("qubot-fleet reader", _ours),
    ("qubot-fleet reader + JSON decode", _ours_decoded),
    ("qubot-fleet scanner (unfinished files)", _scanner),
]


def measure(path: str, repeat: int = 3, progress: Progress | None = None) -> list[Run]:
    """Best of `repeat` per reader, the readers taking turns within each round, so a
    change in machine load hits all of them alike rather than one."""
    best = {name: float("inf") for name, _ in CASES}
    counts = {name: 0 for name, _ in CASES}
    for i in range(repeat):
        for name, fn in CASES:
            if progress:
                progress(text=f"round {i + 1}/{repeat}: {name}")
            t0 = time.perf_counter()
            counts[name] = fn(path)
            best[name] = min(best[name], time.perf_counter() - t0)
    return [Run(name, counts[name], best[name]) for name, _ in CASES]


HEADERS = ("reader", "messages", "best s", "msg/s", "MiB/s", "vs baseline")


def rows(runs: list[Run], size: int) -> list[list[str]]:
    """A row per reader under HEADERS; the first reader is the baseline."""
    base = runs[0]
    return [
        [
            r.name,
            str(r.messages),
            f"{r.seconds:.4f}",
            f"{r.rate():.0f}",
            f"{size / (1 << 20) / r.seconds if r.seconds else 0:.1f}",
            f"{r.rate() / base.rate() if base.rate() else 0.0:.2f}x",
        ]
        for r in runs
    ]
