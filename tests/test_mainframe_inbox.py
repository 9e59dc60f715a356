"""The mainframe loop's inbox: queries and events before qubot states, FIFO within each
lane, and a blocking get that a put from another thread wakes (issue 20: at 256 qubots a
submit waited behind 2,560 states a second)."""

from __future__ import annotations

import queue
import threading
import time

import pytest

from qubot_fleet.nodes.mainframe.events import QubotStateSample, TaskEventSample
from qubot_fleet.nodes.mainframe.inbox import Inbox


def test_states_wait_behind_everything_else_and_each_lane_keeps_its_order() -> None:
    box: Inbox[object] = Inbox(slow=(QubotStateSample,))
    states = [QubotStateSample(f"qf/f/qubot/q{i:02d}/state", b"{}") for i in range(1000)]
    for s in states[:500]:
        box.put(s)
    events = [TaskEventSample(f"qf/f/qubot/q01/event/{i}", b"{}") for i in range(3)]
    for e in events:
        box.put(e)
    for s in states[500:]:
        box.put(s)
    assert len(box) == 1003
    assert [box.get_nowait() for _ in range(3)] == events  # behind 500 states, still first
    assert [box.get_nowait() for _ in range(1000)] == states
    with pytest.raises(queue.Empty):
        box.get_nowait()


def test_get_waits_for_a_put_from_another_thread_and_times_out_when_none_comes() -> None:
    box: Inbox[object] = Inbox(slow=(QubotStateSample,))
    started = time.monotonic()
    with pytest.raises(queue.Empty):
        box.get(timeout=0.05)
    assert time.monotonic() - started >= 0.05
    item = TaskEventSample("qf/f/qubot/q01/event", b"{}")
    threading.Timer(0.05, box.put, args=(item,)).start()
    assert box.get(timeout=5) is item
