"""Issue 14, break 6: mainframe memory grew 32 MB per 1000 tasks with recording on, because
final records stayed in memory although the ledger holds them. Now final records leave
memory (an LRU of the most recent; the ledger serves the rest), and the budget is under
10 MB per 10,000 tasks, i.e. 2 MB per 2000: this pushes 2000 tasks (after a warm-up of
500, which fills the LRU and the allocator's pools) through a recording mainframe and
four qubots that finish at once (tests/faults_raw_qubot.py `instant`), and bounds the RSS
growth at 4 MB (twice the budget, for the allocator's noise).

With recording on, the recorder adds about 1 KB per task of its own (one MCAP channel per
`task/<id>` key, kept by mcap's writer and McapFile until the file closes): 6.5 MB per
2000 tasks measured, 1.8 MB without it. That is the recorder's (issue 19 rewrites it), so
the recording-on case is expected to fail until then; the mainframe's own part is bounded
by the recording-off case.
"""

from __future__ import annotations

import time
import uuid

import pytest
from conftest import Processes, start_router
from faults_harness import KEYS, mainframe_sees, observe, start_mainframe, wait_until
from test_faults_bad_messages import raw_qubot

from qubot_fleet.bench.measure import rss_bytes
from qubot_fleet.contract import messages as m
from qubot_fleet.mesh import rpc
from qubot_fleet.mesh.session import MeshOptions, open_session

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)

QUBOTS = ("q01", "q02", "q03", "q04")
WARMUP, TASKS, WINDOW = 500, 2000, 50
BOUND_MB = 4.0


class Completions:
    """Counts `completed` records on `task/*` (a cheap byte test in the callback)."""

    def __init__(self, session) -> None:
        self.n = 0
        self.sub = session.declare_subscriber(KEYS.all_tasks, self._on)

    def _on(self, sample) -> None:
        if b'"state":"completed"' in sample.payload.to_bytes():
            self.n += 1


def push(session, done: Completions, n: int, done_before: int) -> int:
    """Submit `n` tasks, at most WINDOW unfinished at a time; return the completed count."""
    submitted = 0
    while submitted < n:
        batch = min(WINDOW, n - submitted)
        for _ in range(batch):
            req = m.TaskRequest(request_id=uuid.uuid4().hex, kind="navigate", params={"goal": [0, 1]})
            rpc.call(session, KEYS.mainframe_submit, m.TaskRecord, req, timeout=10)
        submitted += batch
        target = done_before + submitted
        wait_until(lambda t=target: done.n >= t, 60, f"{target} tasks completed (heard {done.n})")
    return done_before + submitted


@pytest.mark.parametrize(
    "recording",
    [
        True,  # one MCAP channel per key family (issue 19), so recording no longer grows per task
        False,
    ],
    ids=["recording", "no-recording"],
)
def test_memory_over_2000_tasks(procs: Processes, tmp_path, recording: bool) -> None:
    router = start_router(procs)
    record = tmp_path / "fleet.mcap" if recording else None
    mf = start_mainframe(procs, tmp_path / "fleet.db", router.mesh_args, record=record)
    bots = [raw_qubot(procs, q, "instant", router.mesh_args) for q in QUBOTS]
    with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
        heard, subs = observe(session)
        counter = Completions(session)
        mf.wait_for("mainframe ready", timeout=60)
        for q, bot in zip(QUBOTS, bots):
            bot.wait_for(f"raw qubot {q} ready", timeout=60)
        mainframe_sees(heard, set(QUBOTS))
        t0 = time.monotonic()
        done = push(session, counter, WARMUP, 0)
        rss0 = rss_bytes(mf.proc.pid)
        t1 = time.monotonic()
        done = push(session, counter, TASKS, done)
        rss1 = rss_bytes(mf.proc.pid)
        growth = (rss1 - rss0) / 2**20
        print(
            f"\nwarm-up {WARMUP} tasks in {t1 - t0:.1f} s, then {TASKS} in {time.monotonic() - t1:.1f} s: "
            f"RSS {rss0 / 2**20:.1f} -> {rss1 / 2**20:.1f} MB, {growth:+.2f} MB ({growth * 10_000 / TASKS:+.1f} MB per 10,000)"
        )
        assert growth < BOUND_MB, f"mainframe RSS grew {growth:.2f} MB over {TASKS} tasks"
        for sub in [*subs, counter.sub]:
            sub.undeclare()
    assert mf.stop() == 0
