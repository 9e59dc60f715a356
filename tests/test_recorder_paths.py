"""`--record` and `record --out` name a file: a device or a pipe is refused in one line,
never numbered beside (`/dev/full.1.mcap`). Real processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, free_port

DEVICE = Path("/dev/full")


@pytest.mark.skipif(not DEVICE.exists(), reason="needs /dev/full")
@pytest.mark.parametrize(
    "argv",
    [
        ["mainframe", "--db", "{tmp}/f.db", "--record", str(DEVICE), "-e", "tcp/127.0.0.1:{port}"],
        ["record", "--out", str(DEVICE), "-e", "tcp/127.0.0.1:{port}"],
    ],
)
def test_a_device_is_refused_not_numbered_beside(tmp_path: Path, argv: list[str]) -> None:
    beside = DEVICE.with_name("full.1.mcap")
    existed = beside.exists()
    args = [a.format(tmp=tmp_path, port=free_port()) for a in argv]
    try:
        res = subprocess.run(
            [sys.executable, "-m", "qubot_fleet", *args], capture_output=True, text=True, timeout=60, cwd=str(ROOT)
        )
        assert not beside.exists() or existed, f"{beside} was written"
    finally:
        if beside.exists() and not existed:
            os.remove(beside)
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "not a regular file" in lines[0], res.stderr
