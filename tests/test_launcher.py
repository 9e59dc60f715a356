"""The launcher's supervision with real child processes and real signals."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from conftest import free_port, wait_until

from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes, router_spec, spread_starts
from qubot_fleet.ops.launcher import Fleet
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.world.grid import load_world


def _router_spec(port: int) -> ProcessSpec:
    return router_spec(f"tcp/127.0.0.1:{port}")


def test_killed_child_is_restarted_with_backoff_and_stop_is_clean(tmp_path: Path) -> None:
    with Fleet([_router_spec(free_port())], tmp_path, restart="on-failure", backoff=0.2) as fleet:
        fleet.start()
        child = fleet.child("router")
        first = child.pid
        os.kill(first, signal.SIGKILL)
        notes: list[str] = []
        wait_until(
            lambda: notes.extend(fleet.poll()) or any("restarted" in n for n in notes), 15, "the router restarted"
        )
        assert any("restarting in 0.2 s" in n for n in notes), notes
        assert any("restarted (restart 1)" in n for n in notes), notes
        assert child.pid != first and child.alive()
        fleet.wait_ready(child, 20)
        codes = fleet.stop()
    assert codes["router"] == 0  # SIGINT was enough: a clean exit
    assert "router ready" in (tmp_path / "router.log").read_text()


def test_restart_never_leaves_a_dead_child_dead(tmp_path: Path) -> None:
    with Fleet([_router_spec(free_port())], tmp_path, restart="never") as fleet:
        fleet.start()
        os.kill(fleet.child("router").pid, signal.SIGKILL)
        fleet.child("router").proc.wait(10)
        dead = fleet.child("router").proc
        notes = fleet.poll()
        assert notes == ["router exited with code -9"]
        # "never" gives up at once: no restart is pending, however long one waits
        assert fleet.child("router").gave_up and fleet.child("router").next_start == 0.0
        assert fleet.poll() == [] and fleet.child("router").proc is dead and not fleet.child("router").alive()


def test_restart_cap(tmp_path: Path) -> None:
    spec = ProcessSpec("bad", ["router", "--mode", "no-such-mode"])  # exits 2 at once
    with Fleet([spec], tmp_path, restart="on-failure", max_restarts=2, backoff=0.01) as fleet:
        fleet.start()
        notes: list[str] = []
        wait_until(lambda: notes.extend(fleet.poll()) or any("giving up" in n for n in notes), 30, "giving up on it")
    assert sum("restarted" in n for n in notes) == 2
    assert "2 restarts, giving up" in notes[-1]


def test_up_starts_the_router_first_then_the_rest_at_once(tmp_path: Path) -> None:
    first, second = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    linked = ProcessSpec("linked", ["router", "-l", second, "-e", first], ready="router ready")
    with Fleet([linked, router_spec(first)], tmp_path, restart="never") as fleet:
        fleet.up(ready_timeout=30)
        assert fleet.child("router").started_at < fleet.child("linked").started_at
        assert sorted(fleet.running()) == ["linked", "router"]
    assert not fleet.running()


def test_plan_spreads_qubots_over_distinct_free_cells() -> None:
    world = load_world("rooms_with_corridor")
    starts = spread_starts(world, 16)
    assert starts[0] == world.start and len(set(starts)) == 16
    assert all(world.is_free(c) for c in starts)
    specs = plan_processes(FleetPlan(qubots=3, qnet=False), world)
    assert [s.name for s in specs] == ["router", "mainframe", "q01", "q02", "q03"]


def test_plan_hands_noise_and_eavesdropper_to_qnet() -> None:
    world = load_world("rooms_with_corridor")
    plan = FleetPlan(qubots=2, qnet_args=["--depolarize", "0.1", "--eavesdrop", "q01,q02"])
    (qnet,) = [s for s in plan_processes(plan, world) if s.name == "qnet"]
    assert (
        qnet.module == "qubot_fleet.nodes.qnet"
        and qnet.args[:1] == ["--fleet"]
        and "--depolarize" in qnet.args
        and "q01,q02" in qnet.args
    )


def test_launch_hands_one_noise_spec_to_every_qubot_and_refuses_a_bad_one() -> None:
    from conftest import run_cli

    from qubot_fleet.quantum.noise import parse_noise

    world = load_world("rooms_with_corridor")
    spec = parse_noise("depolarizing=0.01,t1=50e-6,t2=30e-6").spec()
    qubots = [
        s
        for s in plan_processes(FleetPlan(qubots=3, qnet=False, noise=spec), world)
        if s.module == "qubot_fleet.nodes.qubot"
    ]
    assert len(qubots) == 3
    for s in qubots:
        i = s.args.index("--noise")
        assert parse_noise(s.args[i + 1]) == parse_noise(spec)
    plain = plan_processes(FleetPlan(qubots=1, qnet=False), world)
    assert all("--noise" not in s.args for s in plain)
    bad = run_cli("launch", "--noise", "t1=fast", "--port", "0")
    assert bad.returncode == 2 and "t1 needs a number" in bad.stderr and bad.stderr.count("\n") == 1
