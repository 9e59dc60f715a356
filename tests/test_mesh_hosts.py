"""The multi-host fleet: hosts as network namespaces, a router on each, linked.

Real namespaces, veth links, routers, mainframe and qubot processes; skipped (one line)
where namespaces cannot be made (not root, no iproute2).
"""

from __future__ import annotations

import queue
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qubot_fleet.bench.faultlab.netns import unavailable

WHY = unavailable()
pytestmark = [pytest.mark.skipif(WHY is not None, reason=f"network namespaces: {WHY}"), pytest.mark.long]


@pytest.mark.timeout(120)
def test_task_pinned_to_a_qubot_on_the_other_host_completes(tmp_path: Path) -> None:
    from qubot_fleet.bench.mesh_fleet import mesh_fleet
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.codec import DecodeError, decode
    from qubot_fleet.mesh import rpc
    from qubot_fleet.mesh.session import open_session
    from qubot_fleet.world.grid import load_world

    goal = list(load_world("rooms_with_corridor").free_cells())[-1]
    with mesh_fleet(2, 2, tmp_path, rate=20.0, ready_timeout=90) as mf:
        far = next(q for q, h in mf.host_of.items() if h == 1)
        assert sorted(mf.host_of.values()) == [0, 0, 1, 1]
        records: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        with open_session(mf.client()) as session:
            sub = session.declare_subscriber(mf.keys.all_tasks, lambda s: records.put(s.payload.to_bytes()))
            beats: queue.SimpleQueue[bytes] = queue.SimpleQueue()
            hb = session.declare_subscriber(mf.keys.mainframe_state, lambda s: beats.put(s.payload.to_bytes()))
            deadline = time.monotonic() + 60
            seen_far = False
            while not seen_far and time.monotonic() < deadline:  # the mainframe on host 0 sees `far` on host 1
                try:
                    seen_far = far in decode(beats.get(timeout=0.5), m.MainframeState).qubots
                except (queue.Empty, DecodeError):
                    continue
            hb.undeclare()
            assert seen_far, f"the mainframe never saw {far} across the routers"
            req = m.TaskRequest(
                request_id="cross-host-1", kind="navigate", params={"goal": [int(goal[0]), int(goal[1])]}, qubot=far
            )
            rec = rpc.call(session, mf.keys.mainframe_submit, m.TaskRecord, req, timeout=10.0)
            final = None
            while final is None and time.monotonic() < deadline:
                try:
                    seen = decode(records.get(timeout=0.5), m.TaskRecord)
                except (queue.Empty, DecodeError):
                    continue
                if seen.task_id == rec.task_id and seen.state in m.FINAL_STATES:
                    final = seen
            sub.undeclare()
        assert final is not None, "the task on the other host never ended"
        assert (final.state, final.qubot) == ("completed", far), final.error


@pytest.mark.timeout(150)
def test_bench_mesh_smoke(tmp_path: Path) -> None:
    argv = ["bench", "mesh", "--hosts", "2", "--qubots-per-host", "2", "--tasks", "4", "--rate", "20"]
    out = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", *argv, "--run-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=140,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout
    assert "winner on another host" in text and "router CPU (cores): h0" in text
    assert re.search(r"4 tasks, 4 in flight \(completed 4\)", text), text
    held = re.search(r"partition of host 1: (\d+) tasks held there at the cut; requeued (\d+)", text)
    assert held is not None, text
    assert int(held.group(2)) == int(held.group(1)) >= 1, text  # every held task came back after the lease
    assert "after the heal: 0 of those records changed" in text, text


def _table(text: str) -> dict[str, list[str]]:
    """The side-by-side markdown table: row name -> cells (a repeated name gets `#2`)."""
    out: dict[str, list[str]] = {}
    for row in text.splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if row.startswith("|") and len(cells) > 1 and not set(cells[0]) <= {"-"}:
            name = cells[0] if cells[0] not in out else f"{cells[0]}#2"
            out[name] = cells[1:]
    return out


@pytest.mark.timeout(150)
def test_bench_mesh_smoke_on_shaped_links(tmp_path: Path) -> None:
    argv = ["bench", "mesh", "--hosts", "2", "--qubots-per-host", "2", "--tasks", "4", "--rate", "20"]
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "qubot_fleet",
            *argv,
            "--delay-ms",
            "20",
            "--jitter-ms",
            "2",
            "--run-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=140,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout
    assert re.search(r"links shaped 20 ms \+- 2 each way: 4 tasks, 4 in flight \(completed 4\)", text), text
    table = _table(text)
    # a winner on host 1 had to bid across the shaped link: one round trip, >= 2 x (20 - 2) ms
    n_cross = int(table["submit -> assigned, winner on another host: n"][0])
    if n_cross:
        assert float(table["min / max ms#2"][0].split("/")[0].replace(",", "")) >= 36.0, text
    held = re.search(r"partition of host 1: (\d+) tasks held there at the cut; requeued (\d+)", text)
    assert held is not None and int(held.group(2)) == int(held.group(1)) >= 1, text
    assert "after the heal: 0 of those records changed" in text, text
    assert (tmp_path / "logs" / "shaper-h1.log").read_text().count("shaper ready: shaped 20 ms") == 1
