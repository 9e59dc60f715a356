"""`bench traffic` and `experiment mapf-oneshot` run on small sizes, exit 0, print what
they promise (JSON that parses, one row per planner); bad arguments exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import run_cli


def test_bench_traffic_json_has_a_row_per_planner() -> None:
    r = run_cli("bench", "traffic", "--qubots", "6", "--seconds", "5", "--stopped", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert [row["planner"] for row in out["rows"]] == ["independent", "rhcr", "rhcr-gap", "pibt"]
    assert out["stopped"] == [0] and out["qubots"] == 6
    for row in out["rows"]:
        assert row["ticks"] == 50
        if row["planner"] != "independent":
            assert row["vertex"] == 0 and row["swap"] == 0
        if row["planner"] == "rhcr-gap":
            assert row["following"] == 0


def test_bench_traffic_table() -> None:
    r = run_cli("bench", "traffic", "--map", "warehouse", "--qubots", "4", "--seconds", "3", "--planners", "pibt")
    assert r.returncode == 0, r.stderr
    assert "pibt" in r.stdout and "throughput" in r.stdout and "warehouse" in r.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["--qubots", "0"],
        ["--seconds", "0"],
        ["--planners", "nope"],
        ["--map", "no-such-map"],
        ["--qubots", "4", "--stopped", "4"],
        ["--qubots", "2000"],
    ],
)
def test_bench_traffic_bad_arguments_exit_2(args: list[str]) -> None:
    r = run_cli("bench", "traffic", *args)
    assert r.returncode == 2
    assert r.stderr.strip() and "Traceback" not in r.stderr


def test_mapf_oneshot_quick_json() -> None:
    r = run_cli("experiment", "mapf-oneshot", "--preset", "quick", "--instances", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    planners = {s["planner"] for s in out["summaries"]}
    assert planners == {"cbs", "prioritized", "pibt", "rhcr"}
    assert len(out["trials"]) == 2 * 1 * 2 * 4  # agents x sizes x instances x (CBS + 3 planners)
    for s in out["summaries"]:
        assert 0.0 <= s["success_lo"] <= s["solved"] / s["n"] <= s["success_hi"] <= 1.0


def test_mapf_oneshot_runs_any_step_planner() -> None:
    args = ["--agents", "3", "--sizes", "8", "--instances", "3", "--planners", "rhcr-gap", "independent", "--json"]
    r = run_cli("experiment", "mapf-oneshot", *args)
    assert r.returncode == 0, r.stderr
    rows = {s["planner"]: s for s in json.loads(r.stdout)["summaries"]}
    assert set(rows) == {"cbs", "rhcr-gap", "independent"}


def test_mapf_oneshot_table_and_plot(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    png = tmp_path / "o.png"
    r = run_cli("experiment", "mapf-oneshot", "--agents", "2", "--sizes", "8", "--instances", "2", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert "SOC / optimal" in r.stdout and png.stat().st_size > 0
    again = run_cli(
        "experiment", "mapf-oneshot", "--agents", "2", "--sizes", "8", "--instances", "1", "--plot", str(png)
    )
    assert again.returncode == 2 and "not overwritten" in again.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["--agents", "9"],
        ["--sizes", "2"],
        ["--instances", "0"],
        ["--obstacles", "0.9"],
        ["--preset", "huge"],
        ["--planners", "nope"],
    ],
)
def test_mapf_oneshot_bad_arguments_exit_2(args: list[str]) -> None:
    r = run_cli("experiment", "mapf-oneshot", *args)
    assert r.returncode == 2
    assert r.stderr.strip() and "Traceback" not in r.stderr
