"""A secure fleet on two "hosts": two routers over mTLS, each enforcing the policy, real processes.

Router A carries the mainframe and the CLI; router B, dialling A, carries the qubot. A task
submitted through the CLI's certificate crosses both routers (bid, assign, events, records)
and completes: the access-control policy allows the whole task protocol, across routers.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import Processes, free_port

pytest.importorskip("cryptography")

from qubot_fleet.deployment import security as sec

FLEET = "secfleet"


def test_a_task_crosses_two_secure_routers(procs: Processes, tmp_path: Path) -> None:
    certs, cfg = tmp_path / "certs", tmp_path / "cfg"
    sec.make_certs(certs, ["router-a", "router-b", "mainframe", "cli", "qubot-q01"])
    a, b = sec.tls_endpoint("127.0.0.1", free_port()), sec.tls_endpoint("127.0.0.1", free_port())
    ra = sec.router_config(certs, [a], fleet=FLEET, qubots=["q01"], name="router-a", routers=["router-b"])
    rb = sec.router_config(certs, [b], [a], fleet=FLEET, qubots=["q01"], name="router-b", routers=["router-a"])
    files = {
        "router-a": sec.write_config(cfg / "router-a.json5", ra),
        "router-b": sec.write_config(cfg / "router-b.json5", rb),
    }
    for name, ep in (("mainframe", a), ("cli", a), ("qubot-q01", b)):
        files[name] = sec.write_config(cfg / f"{name}.json5", sec.node_config(certs, name, [ep]))

    for r in ("router-a", "router-b"):
        procs.start("router", "-c", str(files[r]), name=r).wait_for("router ready")
    procs.start(
        "mainframe",
        "--fleet",
        FLEET,
        "--db",
        str(tmp_path / "fleet.db"),
        "-c",
        str(files["mainframe"]),
        name="mainframe",
    ).wait_for("mainframe ready")
    procs.start("qubot", "--id", "q01", "--fleet", FLEET, "-c", str(files["qubot-q01"]), name="q01").wait_for(
        "qubot q01 ready"
    )
    cli = procs.start(
        "task",
        "submit",
        "navigate",
        "--goal",
        "8,8",
        "--fleet",
        FLEET,
        "--wait",
        "--wait-timeout",
        "30",
        "-c",
        str(files["cli"]),
        name="cli",
    )
    line = cli.wait_for("completed", timeout=40)
    assert "on q01" in line, cli.output()
    assert cli.proc.wait(10) == 0, cli.output()
