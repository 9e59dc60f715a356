"""`launch` checks its flags before it starts anything, shows a child's whole error, and
leaves no run folder behind a failed start (issue 15, finding 6). Real processes: the
launch command as a subprocess, and the supervisor starting a real child that fails."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import free_port

from qubot_fleet.ops import local_fleet
from qubot_fleet.ops.launcher import Fleet, ProcessSpec


def launch(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "launch", "--port", str(free_port()), *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=str(tmp_path),
    )


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--eavesdrop", "q01"], "--eavesdrop wants FROM,TO"),
        (["--eavesdrop", "q01,Q/2"], "qubot id in --eavesdrop"),
        (["--fleet", "bad fleet"], "fleet name"),
        (["--max-restarts", "-1"], "--max-restarts must be >= 0"),
        (["--qubot-nice", "20"], "--qubot-nice must be in 0..19"),
    ],
)
def test_bad_flags_are_one_line_before_anything_starts(tmp_path: Path, args: list[str], needle: str) -> None:
    out = launch(tmp_path, *args)
    assert out.returncode == 2 and needle in out.stderr and out.stderr.count("\n") == 1, out.stderr
    assert not (tmp_path / "runs").exists()  # nothing started, no folder made


def test_a_child_that_dies_at_start_shows_its_whole_error_and_leaves_no_run_folder(tmp_path: Path) -> None:
    """It printed the first line (`... last lines of runs/.../qnet.log:`) and nothing after,
    and every failed try left a `runs/<t>/` folder."""
    out = launch(tmp_path, "--qubots", "0", "--no-qnet", "--record", "/proc/nope/fleet.mcap")
    assert out.returncode == 2, out.stderr
    assert "mainframe exited with code 2" in out.stderr, out.stderr
    assert "--record: folder /proc/nope does not exist" in out.stderr, out.stderr  # the child's own line
    assert not (tmp_path / "runs").exists(), list((tmp_path / "runs").rglob("*"))


def test_the_supervisor_keeps_the_childs_lines(tmp_path: Path) -> None:
    run_dir = tmp_path / "runs" / "t1"
    ours = local_fleet.new_run_dir(run_dir)
    spec = ProcessSpec("qnet", ["qnet", "--loss", "7", "-e", f"tcp/127.0.0.1:{free_port()}"], ready="qnet ready")
    with Fleet([spec], run_dir) as fleet, pytest.raises(RuntimeError) as err:
        fleet.start()
    assert "must be a probability in [0, 1], got 7" in str(err.value), err.value
    assert ours == tmp_path / "runs" and local_fleet.remove_failed_run(run_dir, ours)
    assert not (tmp_path / "runs").exists()


def test_a_run_folder_that_was_there_before_is_never_removed(tmp_path: Path) -> None:
    run_dir = tmp_path / "mine"
    run_dir.mkdir()
    (run_dir / "notes.txt").write_text("mine")
    assert not local_fleet.remove_failed_run(run_dir, local_fleet.new_run_dir(run_dir))
    assert (run_dir / "notes.txt").read_text() == "mine"
