"""`bench dispatch` runs once: a real router, mainframe and two qubots, three navigate tasks.

Asserts only that it ran and printed its structure (yardstick, latency rows, the goal
line); no timing assertions.
"""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.timeout(170)
def test_bench_dispatch_smoke(tmp_path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "qubot_fleet",
            "bench",
            "dispatch",
            "--qubots",
            "2",
            "--tasks",
            "3",
            "--rate",
            "20",
            "--echo-queries",
            "10",
            "--task-timeout",
            "40",
            "--run-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=160,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "yardstick: bare query round trip" in out.stdout
    assert "| submit -> assigned " in out.stdout and "| submit -> completed " in out.stdout
    assert "batch auctions: 3 assignments in" in out.stdout
    assert "total cost (batch auctions, replayed)" in out.stdout and "total cost (single auctions" in out.stdout
    assert "batch / single total cost over the stream" in out.stdout
    assert "3 tasks on 2 qubots" in out.stdout
    assert "bench dispatch:" in out.stderr  # progress lines


def test_bench_dispatch_rejects_bad_tasks(capsys) -> None:
    from qubot_fleet.cli import main

    assert main(["bench", "dispatch", "--tasks", "0"]) == 2  # refused before any process starts
    assert "--tasks" in capsys.readouterr().err


def test_the_cost_replay_runs_the_stream_through_both_auctions() -> None:
    """Both auctions place every task of the same stream; in each round of several tasks
    the matching costs no more than one auction per task would on the same bids."""
    from qubot_fleet.bench.dispatch import task_goals
    from qubot_fleet.bench.dispatch_cost import cost_lines, replay_costs
    from qubot_fleet.world.grid import load_world

    world = load_world("rooms_with_corridor")
    goals = task_goals(world, 80, seed=3)
    assert goals == task_goals(world, 80, seed=3)  # the stream is the seed's
    batch = replay_costs(world, goals, 6, 12, "batch")  # more in flight than qubots: rounds of several
    single = replay_costs(world, goals, 6, 12, "single")
    assert batch.assigned == single.assigned == 80
    assert single.tasks_per_round == 1.0 and single.multi_rounds == 0
    assert batch.multi_rounds > 0 and batch.rounds < single.rounds
    assert batch.placed_matched >= batch.placed_one_by_one
    if batch.placed_matched == batch.placed_one_by_one:
        assert batch.matched <= batch.one_by_one + 1e-9
    lines = cost_lines([batch, single])
    assert any(line.startswith("batch / single total cost") for line in lines)


def test_the_closed_loop_never_fills_the_fleet_past_its_concurrency() -> None:
    """An overdue task still holds its qubot: it keeps its place until its final state (or
    three timeouts), so the bench never submits into a fleet it filled itself."""
    from qubot_fleet.bench.dispatch import ClosedLoop

    loop = ClosedLoop(concurrency=2, timeout_ns=10)
    loop.add("a", 0)
    loop.add("b", 5)
    assert not loop.room() and loop.waiting_on() == 2
    assert loop.check(11) == ["a"]  # a is lost as far as the figures go...
    assert not loop.room()  # ...but its qubot may still be driving it
    assert loop.waiting_on() == 1  # the run does not wait for it to end
    assert loop.check(12) == []  # counted once
    loop.ended("a")  # its final state came late: the place is free
    assert loop.room()
    loop.add("c", 20)
    loop.check(36)  # b overdue (31 > 10) and dropped after three timeouts (31 > 30)
    assert "b" not in loop.in_flight and loop.room()
