"""A crowded floor of real qubot processes for a while, one SIGKILLed midway.

The short form of the crowded-fleet run (docs/traffic.md has the 3-minute, 12-qubot one
with its command): a lifelong stream of random navigate goals, every task ends, and the
recording shows no shared cell and no swap, by `replay check` and by an independent
reading of the MCAP's state messages.
"""

from __future__ import annotations

import pytest
from mcap_intervals import conflicts

from qubot_fleet.bench.traffic_fleet import run_fleet_traffic

pytestmark = [pytest.mark.slow, pytest.mark.long]


def test_a_crowded_floor_with_a_kill_records_no_conflict(tmp_path) -> None:
    run = run_fleet_traffic("rooms_with_corridor", 8, 20.0, 7, tmp_path, kill_at=10.0, patience=15.0)
    assert run.killed is not None
    assert run.submitted >= 16 and run.completed >= 8, run
    assert run.unfinished == 0, run  # the killed qubot's pinned task is canceled, as an operator would
    assert all("no progress" in head for head in run.failures), run.failures
    assert run.vertex_conflicts == 0 and run.swaps == 0
    independent = conflicts(run.recording)
    assert independent["vertex"] == [] and independent["swaps"] == []
    assert run.schedule.get("ungranted-moves", 0) == 0 and run.schedule.get("asks", 0) > 0
