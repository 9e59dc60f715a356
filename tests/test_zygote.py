"""Children forked by a zygote (`ops.zygote`), supervised as spawned ones are: real
processes, a real router and mainframe on loopback, ports chosen at run time."""

from __future__ import annotations

import os
import signal
import textwrap
import time
from pathlib import Path

import pytest
from conftest import free_port, wait_until

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes, router_spec
from qubot_fleet.ops.forked import ZygoteClient
from qubot_fleet.ops.launcher import Fleet
from qubot_fleet.ops.process import Ladder, ProcessSpec
from qubot_fleet.ops.supervisor import Supervisor
from qubot_fleet.ops.zygote import ZygoteError
from qubot_fleet.world.grid import load_world

pytestmark = pytest.mark.slow


def _fleet_specs(qubots: int, mainframe: bool) -> tuple[FleetPlan, list[ProcessSpec]]:
    plan = FleetPlan(fleet="zyg", qubots=qubots, endpoint=f"tcp/127.0.0.1:{free_port()}", qnet=False)
    specs = plan_processes(plan, load_world(plan.world))
    return plan, [s for s in specs if mainframe or s.name != "mainframe"]


def _ppid(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        return int(fh.read().rsplit(")", 1)[1].split()[1])


def _zygote_with(
    tmp_path: Path, modules: dict[str, str], preload: tuple[str, ...] = ()
) -> tuple[Supervisor, ZygoteClient]:
    """A zygote that can import the test's own modules (written into tmp_path)."""
    for name, body in modules.items():
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
    client = ZygoteClient.new()
    assert client is not None, "this Linux cannot make a subreaper"
    spec = client.spec(preload)
    spec.env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])
    sup = Supervisor(log_dir=tmp_path / "logs", ladder=Ladder.of(3.0), forker=client)
    sup.spawn(spec, ready_timeout=60)
    return sup, client


def test_a_forked_qubot_comes_up_on_a_real_router_and_takes_a_task(tmp_path: Path) -> None:
    plan, specs = _fleet_specs(1, mainframe=True)
    with Fleet(specs, tmp_path, restart="never", start="zygote") as fleet:
        fleet.up(ready_timeout=60)
        q = fleet.child("q01")
        assert q.forked and fleet.child("mainframe").forked is False
        assert _ppid(q.pid) == os.getpid()  # re-parented to the supervisor, which waits on it
        with open_session(MeshOptions(mode="client", connect=[plan.endpoint])) as session:
            keys = Keys(plan.fleet)
            req = m.TaskRequest(request_id="zyg-1", kind="navigate", params={"goal": [8, 8]})
            rec = rpc.call(session, keys.mainframe_submit, m.TaskRecord, req, timeout=10)

            def final() -> m.TaskRecord | None:
                got = rpc.call(session, keys.mainframe_task(rec.task_id), m.TaskRecord, timeout=5)
                return got if got.state in m.FINAL_STATES else None

            done = wait_until(final, 60, f"task {rec.task_id} final")
        assert done.state == "completed" and done.qubot == "q01", done


SHOW_ZID = """
    import sys
    import time
    from qubot_fleet.mesh.session import MeshOptions, open_session
    with open_session(MeshOptions(mode="client", connect=[sys.argv[1]])) as s:
        print(f"zid {s.zid()}", flush=True)
        time.sleep(60)
"""


def test_two_forked_children_have_distinct_pids_and_zenoh_ids(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sup, _client = _zygote_with(tmp_path, {"show_zid": SHOW_ZID})
    with sup:
        sup.spawn(router_spec(endpoint), ready_timeout=30)
        kids = [sup.spawn(ProcessSpec(f"k{i}", [endpoint], ready="zid ", module="show_zid", fork=True)) for i in (1, 2)]
        for k in kids:
            k.wait_ready(30)
        assert all(k.forked for k in kids)
        assert kids[0].pid != kids[1].pid
        zids = {k.find("zid ") for k in kids}
        assert len(zids) == 2, zids
        assert all(k.alive() for k in kids)  # both sessions open at once
        codes = sup.stop(order=["k1", "k2"])
    # an uncaught KeyboardInterrupt ends a forked child as it ends an interpreter: by SIGINT
    assert codes["k1"] == codes["k2"] == -signal.SIGINT, codes
    assert "KeyboardInterrupt" in kids[0].output()


def test_sigkill_of_a_forked_qubot_is_seen_and_it_is_restarted(tmp_path: Path) -> None:
    _plan, specs = _fleet_specs(1, mainframe=False)
    with Fleet(specs, tmp_path, restart="on-failure", backoff=0.2, start="zygote") as fleet:
        fleet.up(ready_timeout=60)
        q = fleet.child("q01")
        first = q.pid
        os.kill(first, signal.SIGKILL)
        notes: list[str] = []
        wait_until(lambda: notes.extend(fleet.poll()) or any("restarted" in n for n in notes), 20, "q01 restarted")
        assert "q01 exited with code -9; restarting in 0.2 s" in notes, notes
        q.wait_ready(30)
        assert q.forked and q.pid != first and q.alive()


def test_the_stop_ladder_stops_a_forked_qubot_cleanly_with_its_offline_state(tmp_path: Path) -> None:
    plan, specs = _fleet_specs(1, mainframe=False)
    with Fleet(specs, tmp_path, restart="never", start="zygote") as fleet:
        fleet.up(ready_timeout=60)
        states: list[str] = []
        with open_session(MeshOptions(mode="client", connect=[plan.endpoint])) as session:
            sub = session.declare_subscriber(
                Keys(plan.fleet).qubot_state("q01"),
                lambda s: states.append(m.QubotState.model_validate_json(s.payload.to_bytes()).status),
            )
            wait_until(lambda: states, 10, "a state from q01")
            q = fleet.child("q01")
            assert q.forked
            code = q.stop(Ladder.of(10.0))
            wait_until(lambda: "offline" in states, 5, "q01's offline state")
            sub.undeclare()
    assert code == 0, q.tail()
    assert "stopped on SIGINT" in q.output()


THREADED = """
    import threading, time
    threading.Thread(target=time.sleep, args=(3600,), daemon=True).start()
"""
SLEEPER = """
    import sys, time
    print("sleeper up", flush=True)
    time.sleep(60)
"""


def test_a_zygote_holding_a_thread_refuses_to_fork_and_the_start_falls_back_to_spawn(tmp_path: Path) -> None:
    sup, client = _zygote_with(tmp_path, {"threaded": THREADED, "sleeper": SLEEPER}, preload=("threaded",))
    with sup:
        with pytest.raises(ZygoteError, match="2 threads exist in the zygote; refusing to fork"):
            client.fork(ProcessSpec("s", [], module="sleeper"), tmp_path / "s.log")
        assert "refused a request (1 so far)" in sup.child("zygote").output()
        spec = ProcessSpec("s", [], module="sleeper", ready="sleeper up", fork=True)
        spec.env["PYTHONPATH"] = str(tmp_path)
        child = sup.spawn(spec, ready_timeout=30)
        assert not child.forked and child.alive() and _ppid(child.pid) == os.getpid()


def test_bad_requests_get_one_line_each_and_the_zygote_keeps_serving(tmp_path: Path) -> None:
    sup, client = _zygote_with(tmp_path, {"sleeper": SLEEPER})
    with sup:
        bad = [
            (b"{not json", "not JSON"),
            (b"[1, 2]", "not a JSON object"),
            (b'{"module": "no_such_module_here", "args": [], "log": "/dev/null"}', "unknown module"),
            (b'{"module": "sleeper", "args": [1], "log": "/dev/null"}', "args must be a list of strings"),
            (b'{"module": "sleeper", "log": "' + b"x" * 70000 + b'"}', "over 65536"),
        ]
        for raw, why in bad:
            reply = client.ask(raw)
            assert why in reply["error"] and "\n" not in reply["error"], reply
        zygote = sup.child("zygote")
        assert zygote.alive() and f"({len(bad)} so far)" in zygote.output()
        child = sup.spawn(ProcessSpec("s", [], module="sleeper", ready="sleeper up", fork=True), ready_timeout=30)
        assert child.forked


def test_a_dead_zygote_sends_the_next_start_to_spawn(tmp_path: Path) -> None:
    sup, client = _zygote_with(tmp_path, {"sleeper": SLEEPER})
    with sup:
        zygote = sup.child("zygote")
        os.kill(zygote.pid, signal.SIGKILL)
        zygote.wait_exit(10)
        spec = ProcessSpec("s", [], module="sleeper", ready="sleeper up", fork=True)
        spec.env["PYTHONPATH"] = str(tmp_path)
        t0 = time.monotonic()
        child = sup.spawn(spec, ready_timeout=30)
        assert not child.forked and child.alive() and client.fallbacks == 1, time.monotonic() - t0


def test_a_qubot_nice_is_added_to_the_supervisor_s_forked_or_spawned(tmp_path: Path) -> None:
    sup, _client = _zygote_with(tmp_path, {"sleeper": SLEEPER})
    own = os.getpriority(os.PRIO_PROCESS, 0)
    with sup:
        forked = sup.spawn(ProcessSpec("f", [], module="sleeper", ready="sleeper up", fork=True, nice=3))
        spec = ProcessSpec("s", [], module="sleeper", ready="sleeper up", nice=3, env={"PYTHONPATH": str(tmp_path)})
        spawned = sup.spawn(spec)
        for child in (forked, spawned):
            child.wait_ready(30)
        assert forked.forked and not spawned.forked
        assert os.getpriority(os.PRIO_PROCESS, forked.pid) == min(19, own + 3)
        assert os.getpriority(os.PRIO_PROCESS, spawned.pid) == min(19, own + 3)


@pytest.mark.parametrize("start, how, forks", [("zygote", "(forked by a zygote)", 2), ("spawn", "(spawned)", None)])
def test_launch_starts_its_qubots_as_asked(tmp_path: Path, start: str, how: str, forks: int | None) -> None:
    run_dir = tmp_path / "run"
    args = ["launch", "--qubots", "2", "--no-qnet", "--foxglove", "off", "--port", "0", "--run-dir", str(run_dir)]
    with Supervisor(ladder=Ladder.of(15.0)) as sup:
        launch = sup.spawn(ProcessSpec("launch", [*args, "--start", start], ready="Ctrl-C stops"), ready_timeout=90)
        up = launch.find("up in")
        assert up is not None and how in up and "2 qubots" in up, launch.output()
        launch.signal(signal.SIGINT)
        assert launch.wait_exit(60) == 0, launch.tail()
    zygote_log = run_dir / "zygote.log"
    if forks is None:
        assert not zygote_log.exists()
    else:
        assert f"zygote stopped: {forks} forked, 0 refused" in zygote_log.read_text()
        assert "stopped on SIGINT" in (run_dir / "q01.log").read_text()


def test_two_forked_qubots_answer_from_distinct_zenoh_ids(tmp_path: Path) -> None:
    plan, specs = _fleet_specs(2, mainframe=False)
    keys = Keys(plan.fleet)
    with Fleet(specs, tmp_path, restart="never", start="zygote") as fleet:
        fleet.up(ready_timeout=60)
        q1, q2 = fleet.child("q01"), fleet.child("q02")
        assert q1.forked and q2.forked and q1.pid != q2.pid
        with open_session(MeshOptions(mode="client", connect=[plan.endpoint])) as session:

            def replier(qid: str) -> str:  # a bid query without a body: refused, but answered by its session
                replies = list(session.get(keys.qubot_bid(qid), timeout=5))
                assert replies and replies[0].replier_id is not None, qid
                return str(replies[0].replier_id)

            ids = {replier("q01"), replier("q02")}
            assert len(ids) == 2 and str(session.zid()) not in ids, ids
