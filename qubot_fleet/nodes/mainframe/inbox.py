"""The mainframe loop's inbox: two lanes, so a query never waits behind state samples.

Why: at 256 qubots the loop takes in 2,560 QubotState samples a second; with one FIFO
queue a submit arriving behind a backlog of them waited its whole reply timeout on a
loaded machine. States only refresh what
the dispatcher knows of a qubot, so everything else (queries, task events, tokens, bid
and assignment replies) goes first; states are still taken in order, every one decoded
and counted, just later.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from typing import Generic, TypeVar

__all__ = ["Inbox"]

E = TypeVar("E")


class Inbox(Generic[E]):
    """queue.Queue's put/get/get_nowait, with a second, later lane for `slow` types."""

    def __init__(self, slow: tuple[type, ...]) -> None:
        self._slow_types = slow
        self._first: deque[E] = deque()
        self._later: deque[E] = deque()
        self._ready = threading.Condition()

    def put(self, event: E) -> None:
        """Callable from zenoh's threads: appends and wakes the loop, never blocks long."""
        with self._ready:
            (self._later if isinstance(event, self._slow_types) else self._first).append(event)
            self._ready.notify()

    def get_nowait(self) -> E:
        with self._ready:
            return self._pop()

    def get(self, timeout: float) -> E:
        deadline = time.monotonic() + timeout
        with self._ready:
            while not (self._first or self._later):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise queue.Empty
                self._ready.wait(left)
            return self._pop()

    def _pop(self) -> E:
        if self._first:
            return self._first.popleft()
        if self._later:
            return self._later.popleft()
        raise queue.Empty

    def behind(self, event: E, most: int = 1024, most_slow: int = 64) -> list[E]:
        """What is waiting now in `event`'s lane, oldest first (at most `most`, or `most_slow`
        in the later lane): the rest of the burst `event` came in, taken out at once so that
        whatever arrives while it is handled is not part of it (a burst never waits to fill)."""
        slow = isinstance(event, self._slow_types)
        lane = self._later if slow else self._first
        with self._ready:
            return [lane.popleft() for _ in range(min(len(lane), most_slow if slow else most))]

    def __len__(self) -> int:
        with self._ready:
            return len(self._first) + len(self._later)
