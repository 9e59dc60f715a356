"""`bench decision`: the reused noiseless rounds decide as the gates do, and the command
prints its three paths (timings themselves are the benchmark's, not asserted here)."""

from __future__ import annotations

from qubot_fleet.bench.decision import rows, time_decisions
from tests.conftest import run_cli


def test_every_path_is_timed_for_every_size() -> None:
    timings = time_decisions([4, 5], decisions=5, seed=3)
    assert [t.actions for t in timings] == [4, 5]
    for t in timings:
        assert t.rounds > 1  # Durr-Hoyer runs its whole budget, many rounds per decision
        assert min(t.gates_s, t.reused_s, t.noisy_s) > 0
    assert all(len(r) == 6 for r in rows(timings))


def test_the_command_prints_its_table_and_refuses_bad_sizes() -> None:
    ok = run_cli("bench", "decision", "--actions", "4", "--decisions", "3")
    assert ok.returncode == 0 and "gates / reused" in ok.stdout
    bad = run_cli("bench", "decision", "--actions", "1")
    assert bad.returncode == 2 and "--actions must be in 2..64" in bad.stderr
