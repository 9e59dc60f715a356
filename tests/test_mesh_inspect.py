"""`mesh list`, `mesh echo` and `mesh hz` against a real router and a qubot with `--ros2`,
each command a real process of its own (it opens a zenoh session), bounded and Ctrl-C clean."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, run_cli

from qubot_fleet.contract import messages as m
from qubot_fleet.mesh.inspect import Rates

RATE_HZ = 5.0


def mesh(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "mesh", *args], capture_output=True, text=True, env=env, timeout=timeout
    )


def test_rates_from_arrival_times() -> None:
    rates = Rates()
    for i in range(11):
        rates.add("qf/default/qubot/q01/state", 100.0 + 0.1 * i, 50)
    rates.add("0/x/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_ab", 100.0, 10)
    (row, ros) = sorted(rates.rows(2.0), key=lambda r: r["key"], reverse=True)
    assert row["kind"] == "QubotState" and row["count"] == 11 and row["hz"] == 5.5 and row["bytes_per_s"] == 275
    assert ros["kind"] == "ros2 geometry_msgs/msg/PoseStamped"
    p = rates.periods()["qf/default/qubot/q01/state"]
    assert abs(p["hz"] - 10.0) < 1e-9 and p["std_s"] < 1e-9 and p["window"] == 11


def test_bad_key_expression_is_one_line_before_the_mesh() -> None:
    out = run_cli("mesh", "echo", "qf//x", "-e", "tcp/127.0.0.1:9")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "key expression" in out.stderr


@pytest.mark.slow
def test_list_echo_hz_on_a_running_qubot(procs, router) -> None:
    q = procs.start("qubot", "--id", "q01", "--ros2", "--rate", f"{RATE_HZ:g}", *router.mesh_args, name="q01")
    q.wait_for("qubot q01 ready", timeout=20)
    e = router.mesh_args

    listing = mesh("list", "--duration", "2", "--json", *e)
    assert listing.returncode == 0, listing.stderr
    got = json.loads(listing.stdout)
    keys = {k["key"]: k for k in got["keys"]}
    state = keys["qf/default/qubot/q01/state"]
    # 2 s at 5 Hz; the margin covers a loaded machine (and a window that starts mid-period)
    assert state["kind"] == "QubotState" and 0.5 * RATE_HZ <= state["hz"] <= 1.5 * RATE_HZ, state
    pose = [k for k in keys if k.startswith("0/qf/q01/pose/")]
    assert pose and keys[pose[0]]["kind"] == "ros2 geometry_msgs/msg/PoseStamped"
    what = {t["token"]: t for t in got["tokens"]}
    assert what["qf/default/qubot/q01"]["what"] == "qubot_token"
    ros_nodes = [t for t in got["tokens"] if t["what"] == "ros2 node"]
    assert [t["detail"] for t in ros_nodes] == ["/qf/q01"]
    assert any(t["detail"].endswith("/qf/q01/pose [geometry_msgs/msg/PoseStamped]") for t in got["tokens"])

    echo = mesh("echo", "qf/default/qubot/q01/state", "--count", "3", "--json", *e)
    assert echo.returncode == 0, echo.stderr
    lines = [json.loads(line) for line in echo.stdout.splitlines()]
    states = [m.QubotState.model_validate(x["message"]) for x in lines]
    assert len(states) == 3 and [s.seq for s in states] == list(range(states[0].seq, states[0].seq + 3))
    ros = mesh("echo", "0/qf/q01/pose/**", "--count", "2", "--json", *e)
    assert ros.returncode == 0, ros.stderr
    poses = [json.loads(line) for line in ros.stdout.splitlines()]
    assert [p["message"]["pose"]["position"]["y"] for p in poses] == [-4.0, -4.0]  # the map's start (4, 4)
    seqs = [p["attachment"]["sequence_number"] for p in poses]
    assert seqs[1] == seqs[0] + 1
    nothing = mesh("echo", "qf/default/nobody/**", "--duration", "1", *e)
    assert nothing.returncode == 1 and "no samples" in nothing.stderr

    hz = mesh("hz", "qf/default/qubot/q01/state", "--duration", "3", "--json", *e)
    assert hz.returncode == 0, hz.stderr
    final = json.loads(hz.stdout.splitlines()[-1])["rates"]["qf/default/qubot/q01/state"]
    assert 0.7 * RATE_HZ <= final["hz"] <= 1.3 * RATE_HZ and final["window"] >= 8, final

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen(
        [sys.executable, "-m", "qubot_fleet", "mesh", "echo", "qf/**", *e],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert child.stdout is not None and child.stdout.readline().startswith("qf/default/")
        t0 = time.monotonic()
        child.send_signal(signal.SIGINT)
        _out, err = child.communicate(timeout=10)
        assert child.returncode == 0 and "Traceback" not in err, err
        assert time.monotonic() - t0 < 5
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
