"""The QRL study end to end on a small map (the quick preset with a smaller grid),
the summary JSON's shape, the selection rule."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from qubot_fleet.cli import main
from qubot_fleet.experiments.coop_study import CoopJob, run_coop_job
from qubot_fleet.experiments.qrl_measures import ConfigSummary
from qubot_fleet.experiments.qrl_study import best_cell
from qubot_fleet.world.rewards import DEFAULT_REWARDS

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)

SMALL = [
    "--preset", "quick", "--worlds", "two_routes", "--seeds", "3", "--episodes", "80", "--alphas", "0.5",
    "--slip", "0", "0.1", "--max-moves", "8000", "--window", "10", "--cooperative", "1,2",
    "--algorithms", "qrl", "q-learning",
]  # fmt: skip
MEASURES = {
    "algorithm", "world", "slip", "alpha", "hyper", "optimum", "seeds", "converged", "converged_ci",
    "episodes_to_converge", "moves_to_converge", "lockins", "lockin_ci", "behaviour_end", "behaviour_end_ci",
    "stopped_on_episodes", "stopped_on_moves", "best_alpha",
}  # fmt: skip


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_quick_study_end_to_end(tmp_path, capsys, jobs) -> None:
    pytest.importorskip("matplotlib")
    js, cs, png = tmp_path / "s.json", tmp_path / "s.csv", tmp_path / "s.png"
    argv = [
        "experiment",
        "qrl",
        *SMALL,
        "--jobs",
        jobs,
        "--summary-json",
        str(js),
        "--csv",
        str(cs),
        "--plot",
        str(png),
    ]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "QRL study" in out and "### two_routes" in out and "Verdicts" in out
    assert "episodes" in err  # progress
    doc = json.loads(js.read_text())
    # what a bit-for-bit rerun must match besides the code: numpy and its arcsin kernel
    assert doc["platform"]["numpy"] == np.__version__ and doc["platform"]["kernels"]["arcsin"]
    configs = doc["configurations"]
    assert len(configs) == 2 * 2  # 2 algorithms x 1 world x 2 slips x 1 alpha
    for c in configs:
        assert set(c) == MEASURES
        assert c["seeds"] == 3 and 0 <= c["converged"] <= 3 and c["optimum"] == 16
        for key in ("converged_ci", "lockin_ci", "behaviour_end_ci"):
            lo, hi = c[key]
            assert lo <= hi
        for key in ("episodes_to_converge", "moves_to_converge"):
            assert set(c[key]) == {"median", "ci", "median_converged", "ci_converged"} and len(c[key]["ci"]) == 2
            if c[key]["median"] is not None and c[key]["ci"][1] is not None:
                assert c[key]["ci"][0] <= c[key]["median"] <= c[key]["ci"][1]
        assert c["best_alpha"] is True  # one alpha: it is the best
    assert {c["algorithm"] for c in configs} == {"qrl", "q-learning"}
    assert set(doc["chosen_exploration"]) == {"qrl", "q-learning"}
    assert len(doc["tuning"]) == 2 * 2  # 2 algorithms x 2 values x 1 alpha on the tuning world
    families = {t["family"] for t in doc["tests"]}
    assert {"H2", "H2-episodes", "H3", "pairs", "Q4"} <= families
    for t in doc["tests"]:
        assert 0.0 <= t["p"] <= t["p_holm"] <= 1.0 and t["significant"] == (t["p_holm"] < 0.05)
    assert set(doc["verdicts"]) == {"H1", "H2", "H3", "Q4"}
    coop = doc["cooperative"]
    assert sorted((c["algorithm"], c["qubots"]) for c in coop) == [
        ("q-learning", 1), ("q-learning", 2), ("qrl", 1), ("qrl", 2)
    ]  # fmt: skip
    assert all(c["seeds"] == 3 for c in coop)
    assert [r["slip_optimal_route"] for r in doc["slip_optimal"]] == [16, 16]
    assert doc["early_stop_check"] and all("seeds_that_differ" in r for r in doc["early_stop_check"])
    pilot = {r["algorithm"]: r for r in doc["early_stop_pilot"]}
    assert set(pilot) == {"qrl", "q-learning"}
    for r in pilot.values():  # quick: 5 pilot seeds x 2 exploration values x 1 check cell
        assert r["seed_runs"] == 10 and r["early_stop"] == (r["differ"] == 0) == (not r["runs_that_differ"])
    rows = list(csv.DictReader(cs.open()))
    assert len(rows) == 4 and {r["algorithm"] for r in rows} == {"qrl", "q-learning"}
    for name in ("s.png", "s-moves.png", "s-coop.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_study_refuses_to_overwrite_and_bad_options(tmp_path, capsys) -> None:
    mine = tmp_path / "mine.json"
    mine.write_text("{}")
    assert main(["experiment", "qrl", *SMALL, "--summary-json", str(mine)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists" in err[0]
    assert mine.read_text() == "{}"
    for argv, words in (
        (["--preset", "quick", "--slip", "1.5"], "slip"),
        (["--preset", "quick", "--lam", "0.3"], "tunes"),
        (["--preset", "quick", "--worlds", "nowhere"], "no shipped world"),
        (["--preset", "quick", "--algorithms", "dqn"], "unknown algorithm"),
    ):
        assert main(["experiment", "qrl", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], (argv, err)


def _cell(alpha: float, converged: int, median: float | None) -> ConfigSummary:
    block = {"median": median, "ci": [None, None], "median_converged": median, "ci_converged": [None, None]}
    return ConfigSummary(
        "qrl", "w", 0.0, alpha, {}, 24, 20, converged, [0, 1], block, block, 0, [0, 1], 24.0, [24, 24], 0, 0
    )


def test_best_cell_rule() -> None:
    cells = [_cell(0.1, 20, 9000.0), _cell(0.5, 15, 4000.0), _cell(1.0, 14, 1000.0)]
    assert best_cell(cells, 15).alpha == 0.5  # fastest among the reliable ones
    assert best_cell([_cell(0.1, 20, 900.0), _cell(0.2, 20, 900.0)], 15).alpha == 0.1  # ties: smaller alpha
    none_reliable = [_cell(0.1, 3, 5000.0), _cell(0.5, 9, None), _cell(1.0, 9, 7000.0)]
    assert best_cell(none_reliable, 15).alpha == 1.0  # most converged, then fewer median moves


def test_cooperative_fleets_share_one_table_and_count_per_qubot() -> None:
    job = CoopJob("q-learning", "two_routes", 0.5, (), (1, 2), (0, 1, 2), 120, 500, None, 10, 5, DEFAULT_REWARDS)
    solo, pair = run_coop_job(job)
    assert (solo.fleet, pair.fleet) == (1, 2)
    for c in (solo, pair):
        ok = c.converged > 0
        assert ok.sum() >= 2  # two_routes at alpha 0.5 within 120 episodes per qubot (3 seeds)
        assert (c.converged % 5 == 0).all()  # checked at merges, every 5 episodes
        assert np.all(c.fleet_moves[ok] == pytest.approx(c.moves_per_qubot[ok] * c.fleet))
        assert np.all(c.episodes_run >= c.converged + 10 - 5)  # held the optimum for the window


def test_early_stop_is_kept_only_where_the_pilot_shows_it_changes_nothing() -> None:
    """Amendment 3: a rule whose pilot has a run where the first 200-episode optimal
    streak was not the final one runs every study seed to the horizon or the budget.
    SARSA with epsilon-greedy on two_routes (quick preset) is such a rule: its greedy
    route keeps drifting after a streak (4 of 10 pilot runs differed when this was
    written; the test needs only one)."""
    from qubot_fleet.experiments.qrl_config import PRESETS, with_overrides
    from qubot_fleet.experiments.qrl_study import early_stop_holds, run_study

    cfg = with_overrides(PRESETS["quick"], algorithms=("sarsa", "qrl"), slips=(0.0,), coop_sizes=())
    res = run_study(cfg)
    assert res.early_stop["sarsa"] is False
    for alg, keep in res.early_stop.items():
        runs = [o for o in res.pilot if o.algorithm == alg]
        assert runs and keep == early_stop_holds(runs)
        studied = [o for o in res.outcomes.values() if o.algorithm == alg]
        if not keep:  # no seed stopped on convergence: all ran to the horizon or the budget
            assert studied and all(stop != "converged" for o in studied for stop in o.stop)
            assert not [c for c in res.check if c.algorithm == alg]  # nothing to check
    sarsa = [o for o in res.pilot if o.algorithm == "sarsa"]
    assert any((o.first_streak != o.converged).any() for o in sarsa)


def test_first_streak_against_the_final_run() -> None:
    """Hand-made greedy curves: where early stop would stop, and where the final run starts."""
    from qubot_fleet.learning.train import converged_episode, first_streak

    g = [5, 24, 24, 5, 24, 24, 24, 5, 24, 24, 24, 24]
    assert first_streak(g, 24, 3) == 5 and converged_episode(g, 24, 3) == 9  # differ: early stop too early
    assert first_streak(g, 24, 4) == 9 == converged_episode(g, 24, 4)  # the first 4-streak is the final one
    assert first_streak(g, 24, 5) is None and converged_episode(g, 24, 5) is None
    assert first_streak([24, 24], 24, 3) is None and first_streak([24] * 3, 24, 3) == 1


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (OSError, IndexError, ValueError):
                continue
    return out


def test_sigterm_stops_the_study_and_its_workers(tmp_path) -> None:
    """A study with --jobs 2 killed by SIGTERM exits 143 and leaves no worker computing."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "qubot_fleet", "experiment", "qrl", "--preset", "quick", "--jobs", "2",
         "--summary-json", str(tmp_path / "s.json")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:  # the pool's two workers (and a manager)
            workers = [c for c in _children(proc.pid) if "spawn_main" in open(f"/proc/{c}/cmdline").read()]
            time.sleep(0.2)
        assert len(workers) >= 2, "the pool never started"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(os.path.exists(f"/proc/{w}") for w in workers):
            time.sleep(0.1)
        alive = [
            w for w in workers if os.path.exists(f"/proc/{w}") and open(f"/proc/{w}/stat").read().split()[2] != "Z"
        ]
        assert not alive, f"workers still running after SIGTERM: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not (tmp_path / "s.json").exists()  # nothing half-written


def test_the_workers_summarise_and_the_parent_only_files(monkeypatch, tmp_path) -> None:
    """Each tuning and study cell is summarised (bootstrap intervals) where it was trained:
    with the parent's summarise_config broken, a 2-worker study still reports every cell,
    and the inline path returns the same summaries the parent would have computed."""
    from qubot_fleet.experiments import qrl_study
    from qubot_fleet.experiments.qrl_config import PRESETS, with_overrides
    from qubot_fleet.experiments.qrl_measures import summarise_config

    cfg = with_overrides(
        PRESETS["quick"], worlds=("two_routes",), seeds=3, episodes=60, alphas=(0.5,), slips=(0.0,),
        algorithms=("qrl",), coop_sizes=(),
    )  # fmt: skip
    job = qrl_study._job(cfg, "study", "qrl", "two_routes", (0.0,), (0.5,), (0, 1, 2), {"lam": 1.0})
    outs, summaries, _cpu = qrl_study._run_task(job, lambda done, total: None, cfg.resamples)
    assert summaries == [summarise_config(o, cfg.resamples) for o in outs] and len(summaries) == 1
    pilot = qrl_study._pilot_job(cfg, "qrl")
    assert qrl_study._run_task(pilot, lambda done, total: None, cfg.resamples)[1] == []

    def not_here(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("the parent summarised a cell")

    monkeypatch.setattr(qrl_study, "summarise_config", not_here)
    result = qrl_study.run_study(cfg, jobs=2)  # spawned workers import the module afresh
    assert len(result.summaries) == 1 and result.summaries[0].seeds == 3 and result.tuning
