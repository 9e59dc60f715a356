"""`bench fleet` runs once with two real qubot processes, a real recorder and router.

Asserts only that it ran and printed its structure (yardstick, the fleet table, the
per-qubot rows, the goal lines) for both ways to start the qubots, and that the zygote
forked them; no timing or loss assertions.
"""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.timeout(150)
def test_bench_fleet_smoke(tmp_path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "qubot_fleet",
            "bench",
            "fleet",
            "--qubots",
            "2",
            "--seconds",
            "0.5",
            "--yardstick-seconds",
            "0.3",
            "--run-dir",
            str(tmp_path),
            "--plot",
            str(tmp_path / "fleet.png"),
            "--start",
            "zygote",
            "spawn",
        ],
        capture_output=True,
        text=True,
        timeout=140,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "yardstick: bare zenoh subscriber" in out.stdout
    assert "x bare" in out.stdout and "p99 ms" in out.stdout
    assert "cores per qubot" in out.stdout and "USS MB mean" in out.stdout and "Hz per qubot" in out.stdout
    assert "| q01 " in out.stdout and "| q02 " in out.stdout
    assert "goal 2 qubots (zygote) at 10 Hz" in out.stdout and "goal 2 qubots (spawn) at 10 Hz" in out.stdout
    assert "PSS MB mean" in out.stdout and "missing from seq 0" in out.stdout
    assert "2 qubots (zygote), per qubot" in out.stdout and "2 qubots (spawn), per qubot" in out.stdout
    assert "+1 Foxglove client" in out.stdout and "not measured" not in out.stdout, out.stdout
    assert "bench fleet:" in out.stderr  # progress lines
    assert (tmp_path / "fleet2-zygote.mcap").stat().st_size > 0 and (tmp_path / "fleet2-spawn.mcap").stat().st_size > 0
    zygote_log = (tmp_path / "logs2-zygote" / "zygote.log").read_text()
    assert "zygote stopped: 2 forked, 0 refused" in zygote_log, zygote_log
    assert not (tmp_path / "logs2-spawn" / "zygote.log").exists()
    assert (tmp_path / "fleet.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_fleet_rejects_bad_size(capsys) -> None:
    from qubot_fleet.cli import main

    assert main(["bench", "fleet", "--qubots", "0"]) == 2  # refused before any process starts
    assert "--qubots" in capsys.readouterr().err
