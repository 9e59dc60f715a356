"""`qubot-fleet experiment joint-search`: the quick form, its JSON and plot, bad arguments."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from qubot_fleet.experiments.joint_search import make_instance, open_grid, resolve_maps
from qubot_fleet.world.frontier import bfs_distances


def test_the_quick_preset_runs_and_reports_the_crossover() -> None:
    res = run_cli("experiment", "joint-search", "--preset", "quick", "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    rows = report["rows"]
    assert {r["k"] for r in rows} == set(range(2, 8)) and {r["noise"] for r in rows} == {"none", "depolarizing=0.001"}
    for r in rows:
        assert r["decisions"] == 20 and r["classical"] == 5 ** r["k"] - 1
        assert r["auto"] == ("grover" if r["k"] >= 5 else "classical")
    for c in report["crossovers"]:
        assert c["k"] == 5  # the budget (deterministic) first falls below 5^k - 1 at k = 5
    assert all(0.4 < s < 0.55 for s in report["slopes"].values())


@pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None, reason="needs the plot extra")
def test_the_plot_is_written_and_never_overwritten_without_force(tmp_path: Path) -> None:
    png = tmp_path / "joint.png"
    small = ("experiment", "joint-search", "--k", "2", "5", "--instances", "2", "--maps", "open-6x6")
    assert run_cli(*small, "--plot", str(png)).returncode == 0
    assert png.stat().st_size > 1000
    png.write_bytes(b"mine")
    refused = run_cli(*small, "--plot", str(png))
    assert refused.returncode == 2 and "exists" in refused.stderr and png.read_bytes() == b"mine"
    assert run_cli(*small, "--plot", str(png), "--force").returncode == 0 and png.read_bytes() != b"mine"


@pytest.mark.parametrize(
    "bad",
    [
        ("--k", "8"),
        ("--k", "1"),
        ("--instances", "0"),
        ("--noise", "bogus=1"),
        ("--noise", "depolarizing=2"),
        ("--maps", "no_such_map"),
        ("--maps", "open-2x2"),
        ("--preset", "huge"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(bad: tuple[str, ...]) -> None:
    res = run_cli("experiment", "joint-search", *bad)
    assert (
        res.returncode == 2
        and res.stderr.strip()
        and len(res.stderr.strip().splitlines()) <= 3
        and "Traceback" not in res.stderr
    )


def test_instances_cluster_the_group_with_goals_on_the_far_side() -> None:
    for world in [open_grid(12, 12), *resolve_maps(["four_rooms"])]:
        for seed in range(20):
            inst = make_instance(world, 7, np.random.default_rng(seed))
            cells = [c for c, _ in inst.members]
            assert len(set(cells)) == 7 and not set(cells) & set(inst.occupied)
            spread = max(bfs_distances(~world.blocked, [cells[0]])[c] for c in cells)
            assert spread <= 6  # the k nearest cells of one centre
            goals = [g for _, g in inst.members if g is not None]
            assert len(set(goals)) == len(goals) and not set(goals) & set(cells)
