"""`qubot-fleet experiment patrol --preset quick` end to end (in-process: no zenoh involved),
and the intervals it reports."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest
from conftest import run_cli

from qubot_fleet.stats import clopper_pearson, wilson


def test_wilson_and_clopper_pearson_match_published_values() -> None:
    # Wilson score 95%: 5/10 -> (0.2366, 0.7634), 0/10 -> (0, 0.2775); Clopper-Pearson
    # 95%: 5/10 -> (0.1871, 0.8129), 0/10 -> (0, 0.3085) (standard tables)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert clopper_pearson(5, 10) == pytest.approx((0.1871, 0.8129), abs=1e-4)
    assert clopper_pearson(0, 10) == pytest.approx((0.0, 0.3085), abs=1e-4)
    assert clopper_pearson(10, 10)[1] == 1.0


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, Path]:
    out = tmp_path_factory.mktemp("patrol")
    png, table = out / "patrol.png", out / "patrol.csv"
    run = run_cli("experiment", "patrol", "--preset", "quick", "--plot", str(png), "--csv", str(table))
    assert run.returncode == 0, run.stderr[-2000:]
    assert "experiment patrol: 20/20 " in run.stderr  # progress reached the end (cli.ui's last line)
    return run.stdout, png, table


def test_quick_preset_reports_m90_for_both_sensors_and_a_verdict(quick: tuple[str, Path, Path]) -> None:
    stdout, png, table = quick
    row = re.search(r"^1\s+0\.1\s+([\d.e+-]+) \[([\d.e+-]+), ([\d.e+-]+)\]\s+([\d.e+-]+) \[", stdout, re.M)
    assert row, stdout
    squid, lo, hi, hall = (float(row.group(i)) for i in range(1, 5))
    assert lo <= squid <= hi
    # the noise budget (docs/robot.md, H2): tilt-limited SQUID ~35 nT vs Hall ~200 nT -> ~5x;
    # a factor 2 either way allowed, and far from the ~1e6 of the sensors' intrinsic noise
    assert 2.5 < hall / squid < 12
    assert "verdict:" in stdout and "load average" in stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    with table.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["sensor"] for r in rows} == {"squid", "hall"} and len(rows) == 18
    assert all(int(r["sites"]) >= 200 for r in rows)
    for sensor in ("squid", "hall"):
        pd = [float(r["pd"]) for r in rows if r["sensor"] == sensor]
        assert pd[0] < 0.1 and pd[-1] > 0.95  # the grid spans the detection step
        assert all(b >= a - 0.1 for a, b in zip(pd, pd[1:]))  # rising, within noise


def test_clean_sites_false_alarm_rate_is_near_the_target(quick: tuple[str, Path, Path]) -> None:
    stdout = quick[0]
    rates = re.findall(r"^(squid|hall)\s+0\.1\s+2000\s+(\d+)\s+", stdout, re.M)
    assert len(rates) == 2
    for _sensor, alarms in rates:
        # 2000 clean surveys at P_fa 1e-3: 2 expected; 12 or more has p < 1e-5 under the target
        assert int(alarms) < 12


def test_patrol_refuses_bad_flags_and_existing_files(quick: tuple[str, Path, Path]) -> None:
    assert run_cli("experiment", "patrol", "--sites", "0").returncode == 2
    again = run_cli("experiment", "patrol", "--plot", str(quick[1]))
    assert again.returncode == 2 and "exists" in again.stderr
