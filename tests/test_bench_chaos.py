"""`qubot-fleet bench chaos` in its one-minute form, as CI runs it (real processes).

The schedule is a pure function of the seed; the run attacks a real fleet (qubot
kills, a router blip, a mainframe kill, a full ledger disk where root may mount a
tmpfs) and checks from the ledger, the qubots' logs and every rolled recording that
every task ended exactly once. The command's exit code is the verdict.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from qubot_fleet.bench.chaos import schedule

pytestmark = [pytest.mark.slow, pytest.mark.long]


def test_the_schedule_is_the_seed_s() -> None:
    a, b, c = schedule(3, 2.0), schedule(3, 2.0), schedule(4, 2.0)
    assert a == b and a != c
    kinds = {x.kind for x in a}
    assert kinds == {"qubot-kill", "router-blip", "mainframe-kill", "disk-full"}
    assert all(0 < x.at_s < 120 for x in a) and a == sorted(a, key=lambda x: x.at_s)
    assert "disk-full" not in {x.kind for x in schedule(3, 2.0, disk=False)}


def test_one_minute_of_chaos_ends_every_task_exactly_once(tmp_path: Path) -> None:
    out = tmp_path / "chaos.json"
    res = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "bench", "chaos", "--seed", "7", "--minutes", "1", "--qubots", "3",
         "--run-dir", str(tmp_path / "run"), "--json", str(out)],
        capture_output=True, text=True, timeout=600, cwd=str(ROOT),
    )  # fmt: skip
    print(res.stdout[-3000:])
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["held"] and result["submitted"] >= 20, result
    made = result["attacks"]
    assert made["qubot-kill"] >= 3 and made["router-blip"] >= 1 and made["mainframe-kill"] == 1, made
    states = result["states"]  # completed, or failed waiting for a cell (the traffic rules' bounded wait)
    assert set(states) <= {"completed", "failed"} and sum(states.values()) == result["submitted"], states
    assert states.get("completed", 0) >= 0.9 * result["submitted"], states
    assert result["recordings"] >= 2  # rolled, and the killed run's file besides
