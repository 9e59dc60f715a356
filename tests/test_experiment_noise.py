"""experiment noise: its intervals, its noise levels, the noisy Table 1 formula, a tiny run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import run_cli

from qubot_fleet.experiments.noise import GATE_TIME, level_noise, run_route
from qubot_fleet.experiments.noise_table import best_iterations, noisy_success, sample_success
from qubot_fleet.stats import bootstrap_mean, wilson
from qubot_fleet.world.grid import load_world


def test_wilson_and_bootstrap() -> None:
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-3)  # the textbook value for 0/20
    lo, hi = wilson(10, 20)
    assert lo < 0.5 < hi and lo == pytest.approx(1 - hi)
    mean, lo, hi = bootstrap_mean([24, 24, 26, 30], np.random.default_rng(0))
    assert mean == 26 and 24 <= lo < mean < hi <= 30


def test_level_noise_errs_with_probability_eps_per_operation() -> None:
    for eps in (0.001, 0.1):
        m = level_noise(eps)
        gamma, _ = m.damping(GATE_TIME)
        assert m.depolarizing == eps and gamma == pytest.approx(eps)
    assert level_noise(0.0).is_noiseless


def test_noisy_grover_formula_limits_and_trajectories() -> None:
    dim = 128
    theta = math.asin(math.sqrt(1 / dim))
    assert noisy_success(dim, 6, 0.0) == pytest.approx(math.sin(13 * theta) ** 2)
    assert noisy_success(dim, 5000, 0.5) == pytest.approx(1 / dim)  # fully depolarized: a guess
    j, p, q = best_iterations(dim, 0.0)
    assert q == pytest.approx((j + 1) / p) and q < (dim + 1) / 2
    rng = np.random.default_rng(3)
    trials = 1500
    for j, eps in ((6, 0.1), (20, 0.05)):
        k = sum(sample_success(dim, j, eps, rng) for _ in range(trials))
        want = float(noisy_success(dim, j, eps))
        assert abs(k / trials - want) < 4 * math.sqrt(want * (1 - want) / trials)  # 4 sd


def test_a_planning_route_and_a_tiny_cli_run(tmp_path) -> None:
    world = load_world("rooms_with_corridor")
    run = run_route(world, "plan", 0.0, seed=1)
    assert run.success and run.moves == 24 and run.differed == 0 and run.oracle_queries == 24 * 51
    with pytest.raises(ValueError, match="amplitudes"):
        run_route(world, "policy", 0.0, seed=1)
    png = tmp_path / "n.png"
    png.write_text("mine")
    refused = run_cli("experiment", "noise", "--plot", str(png))
    assert refused.returncode == 2 and "not overwriting" in refused.stderr and png.read_text() == "mine"
    args = ["experiment", "noise", "--seeds", "1", "--levels", "0", "--arms", "plan-lean", "--table-eps", "0"]
    ok = run_cli(*args, "--trials", "5", "--csv", str(tmp_path / "n"))
    assert ok.returncode == 0, ok.stderr
    assert "plan-lean" in ok.stdout and (tmp_path / "n_routes.csv").exists() and (tmp_path / "n_table.csv").exists()


def test_the_quick_preset_is_what_runs_unless_a_flag_says_otherwise(monkeypatch: pytest.MonkeyPatch) -> None:
    """The quick preset's work, not its run (13 s of CPU): the arms, levels and seeds it
    hands to the experiment, and that a flag still wins over it."""
    from qubot_fleet.experiments import noise as ex

    seen: list[tuple] = []

    def fake(world, levels, seeds, arms, table_eps, trials, progress):  # type: ignore[no-untyped-def]
        seen.append((tuple(levels), tuple(seeds), tuple(arms), tuple(table_eps), trials))
        return ex.NoiseReport((), [], [])

    monkeypatch.setattr(ex, "noise_experiment", fake)
    monkeypatch.setattr(ex, "report_tables", lambda report, world, wide: [])
    assert run_cli("experiment", "noise", "--preset", "quick").returncode == 0
    assert run_cli("experiment", "noise", "--preset", "quick", "--seeds", "5").returncode == 0
    quick = ex.PRESETS["quick"]
    assert seen[0] == (quick.levels, tuple(range(quick.seeds)), quick.arms, quick.table_eps, quick.trials)
    assert seen[1][1] == tuple(range(5))
    # the full planner (51 noisy queries a decision) is the expensive arm; quick leaves it out
    full = ex.PRESETS["full"]
    assert "plan" not in quick.arms and full.arms == ex.ARMS and full.seeds == 20


def test_the_compact_noisy_table_fits_80_columns() -> None:
    from qubot_fleet.experiments.noise_table import COMPACT_COLUMNS, format_table, noisy_row

    rows = [noisy_row(a, e, 0, np.random.default_rng(0)) for a in (100, 10**8) for e in (0.0, 1e-3)]
    head, body = format_table(rows, wide=False)
    wide_head, _ = format_table(rows)
    assert head == list(COMPACT_COLUMNS) and len(wide_head) == 14
    widths = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(head)]
    assert sum(widths) + 2 * (len(widths) - 1) <= 80
