"""Table 1 experiment and the Grover bench command (small, fast settings)."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qubot_fleet.experiments.grover_table import grover_table_row


def test_table_row_dense_and_subspace_measure_the_same_algorithm() -> None:
    rng = np.random.default_rng(10)
    dense = grover_table_row(1000, rng, trials=200, dense_max_qubits=10)
    sub = grover_table_row(1000, rng, trials=200, dense_max_qubits=9)
    assert (dense.path, sub.path) == ("dense", "subspace")
    for row in (dense, sub):
        assert row.qubits == 10 and row.iterations == 25
        assert row.grover_analytic == 10_000 * 25 and row.classical_paper == 10_000 * 1000
        # retries are rare (p_fail = 5.4e-4), so a state costs j + 1 = 26 queries, rarely 52
        assert 26 <= row.measured_per_state <= 26 * 1.05
        sd = math.sqrt(row.bound * (1 - row.bound) / row.trials)
        assert row.first_try_success >= row.bound - 3 * sd
    assert dense.max_amplitude_diff < 1e-12 and math.isnan(sub.max_amplitude_diff)
    # random-order classical search: uniform position 1..1000, mean 500.5, sd of the mean 20
    assert abs(dense.classical_measured / 10_000 - 500.5) < 100


def test_table_row_counts_retries() -> None:
    """N_a = 5 on 3 qubits: int(pi/4theta) = 2 iterations succeed with p = 0.945, so some
    trials need a second attempt, and the mean cost is (j + 1)/p."""
    rng = np.random.default_rng(5)
    row = grover_table_row(5, rng, trials=2000, dense_max_qubits=10)
    p = math.sin(5 * math.asin(math.sqrt(1 / 8))) ** 2
    assert row.success_analytic == pytest.approx(p, abs=1e-12)
    expected = (row.iterations + 1) / p  # geometric number of attempts
    # sd of the mean of 2000 geometric draws: sqrt(1-p)/p * 3 / sqrt(2000) ~ 0.016; 6 sd margin
    assert abs(row.measured_per_state - expected) < 0.1


def test_grover_table_cli_writes_csv(tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "qubot_fleet",
            "experiment",
            "grover-table",
            "--actions",
            "100",
            "1e9",
            "--trials",
            "200",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Table 1 measured" in proc.stdout
    rows = list(csv.DictReader(out.open()))
    assert [int(r["actions"]) for r in rows] == [100, 10**9]
    assert rows[1]["path"] == "subspace" and int(rows[1]["qubits"]) == 30
    bad = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "experiment", "grover-table", "--actions", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "--actions" in bad.stderr


def test_the_default_table_fits_80_columns_and_wide_has_every_column() -> None:
    from conftest import run_cli

    from qubot_fleet.experiments.grover_table import HEADERS

    argv = ("experiment", "grover-table", "--actions", "100", "1e8", "--trials", "5")
    compact, wide = run_cli(*argv), run_cli(*argv, "--wide")
    assert compact.returncode == wide.returncode == 0, compact.stderr + wide.stderr
    assert max(len(line) for line in compact.stdout.splitlines()) <= 80, compact.stdout
    assert "subspace" not in compact.stdout and "--wide" in compact.stdout
    assert all(h in wide.stdout for h in HEADERS) and "subspace" in wide.stdout


def test_bench_grover_runs_small() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "bench", "grover", "--qubits", "6", "--repeats", "1", "--no-external"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith("6 "))
    assert "dense" in proc.stdout and len(line.split()) == 11
