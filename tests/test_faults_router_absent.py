"""Daemons started (or restarted) while their router is down wait for it (real processes).

deploy/README.md says so: a qubot, mainframe, qnet or recorder whose router is not
there yet waits and comes up with it; only the CLI gives up at once.
"""

from __future__ import annotations

import signal
import time

import pytest
from conftest import Processes, free_port, start_router, wait_until
from faults_harness import mainframe_sees, observe

from qubot_fleet.mesh.session import MeshOptions, open_session

pytestmark = pytest.mark.slow


def test_a_qubot_and_a_mainframe_wait_for_a_router_that_is_down(procs: Processes, tmp_path) -> None:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    mesh = ["-m", "client", "-e", endpoint]
    qubot = procs.start("qubot", "--id", "q01", "--start", "0,0", "--rate", "10", *mesh, name="q01")
    mainframe = procs.start("mainframe", "--db", str(tmp_path / "f.db"), *mesh, name="mainframe")
    qubot.wait_for("waiting for it", timeout=30)
    mainframe.wait_for("waiting for it", timeout=30)
    time.sleep(2.0)  # a while with no router: both still there
    assert qubot.proc.poll() is None, qubot.output()
    assert mainframe.proc.poll() is None, mainframe.output()

    start_router(procs, port)
    qubot.wait_for("qubot q01 ready", timeout=30)
    mainframe.wait_for("mainframe ready", timeout=30)
    with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
        heard, subs = observe(session)
        mainframe_sees(heard, {"q01"})
        wait_until(lambda: heard.qubot_states(), 10, "the qubot's state")
        for sub in subs:
            sub.undeclare()
    qubot.signal(signal.SIGTERM)
    assert qubot.wait_exit(20) == 0


def test_a_daemon_told_to_stop_while_it_waits_exits_0(procs: Processes) -> None:
    qubot = procs.start("qubot", "--id", "q02", "-m", "client", "-e", f"tcp/127.0.0.1:{free_port()}", name="q02")
    qubot.wait_for("waiting for it", timeout=30)
    qubot.signal(signal.SIGTERM)
    assert qubot.wait_exit(20) == 0, qubot.output()
