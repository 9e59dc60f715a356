"""The task and status commands' failures: one line on stderr, exit code 2, before and
without a mainframe. (The commands against a running mainframe are in
test_mainframe_fleet.py, which starts the fleet once.)"""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import ROOT, Router, free_port

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)


def cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "qubot_fleet", *args], capture_output=True, text=True, timeout=timeout, cwd=str(ROOT)
    )


def one_line_exit_2(out: subprocess.CompletedProcess, *needles: str) -> None:
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert out.stdout == "" and out.stderr.count("\n") == 1, out.stderr
    for needle in needles:
        assert needle in out.stderr


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["task", "submit", "navigate", "--goal", "8"], "--goal"),
        (["task", "submit", "navigate", "--goal", "8,8", "--priority", "12"], "priority"),
        (["task", "submit", "navigate", "--goal", "8,8", "--qubot", "Q/1"], "qubot"),
        (["task", "submit", "learn", "--episodes", "0"], "episodes"),
        (["task", "submit", "teleport", "--peer", "q02", "--state", "0", "0"], "zero vector"),
        (["task", "list", "--state", "sleeping"], "--state"),
        (["task", "show", "T/1"], "task id"),
        (["task", "list", "--fleet", "Bad Fleet"], "fleet"),
    ],
)
def test_invalid_arguments(argv: list[str], needle: str) -> None:
    one_line_exit_2(cli(*argv, "-e", f"tcp/127.0.0.1:{free_port()}"), needle)


def test_no_router_at_all() -> None:
    one_line_exit_2(cli("task", "list", "-e", f"tcp/127.0.0.1:{free_port()}"), "cannot join the mesh")


def test_no_mainframe_on_the_mesh(router: Router) -> None:
    for argv in (["task", "submit", "navigate", "--goal", "8,8"], ["task", "list"], ["status"]):
        one_line_exit_2(cli(*argv, "--timeout", "1", *router.mesh_args), "no mainframe")


def test_the_endpoint_comes_from_qubot_fleet_connect_when_no_e_is_given(router: Router) -> None:
    """Issue 15: an environment variable naming the endpoint, used by every command."""
    import os

    env = dict(os.environ, QUBOT_FLEET_CONNECT=router.endpoint)
    out = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "task", "list", "--timeout", "1"],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=str(ROOT),
        env=env,
    )
    one_line_exit_2(out, "no mainframe")  # it reached the router named by the variable
    env["QUBOT_FLEET_CONNECT"] = f"tcp/127.0.0.1:{free_port()}"
    out = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "status"], capture_output=True, text=True, timeout=30, env=env
    )
    one_line_exit_2(out, "no zenoh router at tcp/127.0.0.1:", "qubot-fleet router")


def test_watching_a_task_that_outlives_the_duration_ends_with_exit_0(tmp_path, procs, router: Router) -> None:
    """`task watch ID --duration 2` on a task not final: it prints the task as it stands and
    exits 0 (the task goes on), not an error with the usage code 2. No qubot runs, so the
    task stays queued past the duration."""
    mainframe = procs.start("mainframe", "--db", str(tmp_path / "f.db"), *router.mesh_args)
    mainframe.wait_for("mainframe ready", timeout=30)
    submitted = cli("task", "submit", "navigate", "--goal", "8,8", *router.mesh_args)
    assert submitted.returncode == 0, submitted.stderr
    task_id = submitted.stdout.split()[0]
    watched = cli("task", "watch", task_id, "--duration", "2", *router.mesh_args)
    assert watched.returncode == 0, (watched.stdout, watched.stderr)
    assert task_id in watched.stdout and "queued" in watched.stdout and "error" not in watched.stderr
