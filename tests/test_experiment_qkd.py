"""`experiment qkd`: the key-rate sweep lies where Eq. 2 says, and the command draws it."""

from __future__ import annotations

from pathlib import Path

from conftest import run_cli

from qubot_fleet.experiments.qkd import asymptotic_rate, bound_rate, key_rate_sweep, one_block


def test_measured_rates_lie_between_the_bound_at_f_1_and_at_f_1_2() -> None:
    (p,) = key_rate_sweep([0.02], [20_000], seeds=5)
    assert p.keys == 5 and 1.1 < p.efficiency_mean < 1.2
    # the sample's QBER scatters around Q, so the mean is held to the band with the interval
    assert p.bound_cascade - p.rate_ci95 <= p.rate_mean <= p.bound_shannon + p.rate_ci95
    assert p.rate_mean < 0.5 * p.asymptotic == 0.5 * asymptotic_rate(0.02)
    assert abs(p.net_rate_mean - (p.rate_mean - 192 / 20_000)) < 1e-12


def test_below_the_minimum_block_nothing_is_left() -> None:
    assert bound_rate(0.02, 3000, 1.2, 1e-10, 1e-15) == 0.0  # finite_key.min_sifted_length: 3251
    r = one_block(0.02, 3000, seed=1)
    assert r["length"] == 0 and r["net_rate"] < 0


def test_the_command_prints_both_sweeps_and_draws_them(tmp_path: Path) -> None:
    png = tmp_path / "rate.png"
    out = run_cli(
        "experiment",
        "qkd",
        "--qbers",
        "0.01",
        "0.05",
        "--at-sizes",
        "5000",
        "--sizes",
        "2000",
        "20000",
        "--at-qbers",
        "0.02",
        "--seeds",
        "2",
        "--plot",
        str(png),
    )
    assert out.returncode == 0, out.stderr
    assert "against QBER" in out.stdout and "against the sifted block" in out.stdout
    assert png.stat().st_size > 10_000
    bad = run_cli("experiment", "qkd", "--qbers", "0.6")
    assert bad.returncode == 2 and "QBERs must be in [0, 0.5)" in bad.stderr


def test_fleet_runs_are_read_as_typed_results_and_a_failed_one_counts_as_an_abort() -> None:
    """`--fleet` reads each run's QkdResult; a failed task, or a result that fails its
    model, is kept as an abort with its reason, and the pooled QBER weighs each sample."""
    from qubot_fleet.experiments.qkd_fleet import Link, run_result, run_rows, summarize

    good = {
        "aborted": False,
        "peer": "q02",
        "bits": 4096,
        "qber_tolerance": 0.05,
        "sample_size": 100,
        "qber": 0.02,
        "arrived": 4096,
        "sifted_length": 2048,
        "leaked_bits": 11,
        "final_length": 600,
        "key_length": 408,
        "auth_segment": "pre-shared",
    }
    ok = run_result("completed", good, None)
    failed = run_result("failed", {**good, "sample_size": 300, "qber": 0.06}, "peer gone")
    broken = run_result("completed", {"aborted": "maybe"}, None)
    assert not ok.aborted and ok.key_length == 408
    assert failed.aborted and failed.reason == "peer gone" and failed.key_length == 0
    assert broken.aborted and broken.reason and broken.reason.startswith("qkd result")
    summary = summarize(4096, Link(), [ok, failed, broken])
    assert summary["aborted"] == 2 and summary["sample"] == 400
    assert abs(summary["qber_mean"] - (0.02 * 100 + 0.06 * 300) / 400) < 1e-12
    rows = run_rows([ok, failed, broken])
    assert rows[0][4] == "0.0200" and rows[0][-1] == "authenticated by pre-shared"
    assert rows[1][-1] == "aborted: peer gone" and rows[2][4] == "-"
