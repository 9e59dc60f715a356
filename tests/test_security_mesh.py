"""Security against a real router (`qubot-fleet router -c FILE`): mTLS, passwords, access control.

One router per module, with the configs rendered by `qubot_fleet.deployment.security`; sessions
are opened in this process and, for the intruder, in a real child process that reads its
config file the way every fleet command does (`-c FILE`, mode taken from the file).
Every "denied" check has a positive control on the same router, so a test cannot pass
because nothing works at all.
"""

from __future__ import annotations

import json
import queue
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, Processes, Supervised, free_port, wait_until

from qubot_fleet.mesh.matching import wait_matching
from qubot_fleet.ops.process import ProcessSpec

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("cryptography")

from qubot_fleet.deployment import security as sec  # noqa: E402

FLEET = "sec"
F = f"qf/{FLEET}"
NAMES = ["router", "mainframe", "cli", "qnet", "recorder", "qubot-q01", "qubot-q02"]
# How long a sample or a query may take on loopback before we call it "not delivered".
# Allowed traffic arrives in a few ms; 0.8 s is a margin of more than 100x.
SETTLE = 0.8


class SecureMesh:
    def __init__(self, certs: Path, endpoint: str, router: Supervised) -> None:
        self.certs = certs
        self.endpoint = endpoint
        self.router = router

    def config(self, name: str, **kw: Any) -> dict[str, Any]:
        kw.setdefault("wait_for_router", False)
        return sec.node_config(self.certs, name, [self.endpoint], **kw)

    def open(self, name: str | dict[str, Any], **kw: Any) -> Any:
        conf = self.config(name, **kw) if isinstance(name, str) else name
        return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


@pytest.fixture(scope="module")
def mesh(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SecureMesh]:
    tmp = tmp_path_factory.mktemp("secure")
    certs = tmp / "certs"
    sec.make_certs(certs, NAMES)
    sec.make_certs(tmp / "rogue", ["qubot-q01"])  # same name, another CA
    endpoint = sec.tls_endpoint("127.0.0.1", free_port())
    path = sec.write_config(
        tmp / "router.json5", sec.router_config(certs, [endpoint], fleet=FLEET, qubots=["q01", "q02"])
    )
    procs = Processes()
    try:
        router = procs.start("router", "-c", str(path), name="router")
        router.wait_for("router ready", timeout=20)
        yield SecureMesh(certs, endpoint, router)
    finally:
        procs.close()


def _refused(mesh: SecureMesh, conf: dict[str, Any]) -> str:
    with pytest.raises(zenoh.ZError) as info, mesh.open(conf):
        pass
    return str(info.value)


def _drain(q: queue.Queue[Any], wait: float = SETTLE) -> list[Any]:
    """What the queue holds after `wait` seconds: the window in which something that must
    not arrive would have (a sleep that bounds an absence, not a wait for a presence)."""
    time.sleep(wait)
    out = []
    while not q.empty():
        out.append(q.get())
    return out


def _get(session: Any, selector: str, payload: bytes = b"{}") -> list[bytes]:
    return [r.ok.payload.to_bytes() if r.ok else b"ERR" for r in session.get(selector, payload=payload, timeout=SETTLE)]


def test_without_a_fleet_certificate_nothing_connects(mesh: SecureMesh) -> None:
    with mesh.open("cli") as ok:  # control: the right certificate connects
        assert ok.info.routers_zid()
    no_cert = mesh.config("cli")
    tls = no_cert["transport"]["link"]["tls"]
    tls["enable_mtls"] = False
    del tls["connect_certificate"], tls["connect_private_key"]
    _refused(mesh, no_cert)
    rogue = sec.node_config(mesh.certs.parent / "rogue", "qubot-q01", [mesh.endpoint], wait_for_router=False)
    _refused(mesh, rogue)
    plain = {
        "mode": "client",
        "connect": {"endpoints": [mesh.endpoint.replace("tls/", "tcp/")]},
        "scouting": {"multicast": {"enabled": False}},
    }
    _refused(mesh, plain)
    assert mesh.router.proc.poll() is None


def test_a_wrong_password_or_user_is_refused(mesh: SecureMesh) -> None:
    wrong = mesh.config("cli")
    wrong["transport"]["auth"]["usrpwd"]["password"] = "not-the-password"
    _refused(mesh, wrong)
    stranger = mesh.config("cli")
    stranger["transport"]["auth"]["usrpwd"].update(user="mallory", password="x")
    _refused(mesh, stranger)
    anonymous = mesh.config("cli")
    del anonymous["transport"]["auth"]["usrpwd"]
    _refused(mesh, anonymous)


INTRUDER = textwrap.dedent(
    """
    import json, sys, time
    from qubot_fleet.mesh.session import MeshOptions, open_session
    fleet_base, path = sys.argv[1], sys.argv[2]
    # mode is not given: it comes from the file, as for `qubot-fleet qubot -c FILE`
    with open_session(MeshOptions(mode="peer", config_file=path, mode_given=False)) as s:
        print("intruder ready", flush=True)
        for i in range(6):
            s.put(f"{fleet_base}/qubot/q01/state", json.dumps({"own": i}))
            s.put(f"{fleet_base}/qubot/q02/state", json.dumps({"forged": i}))
            s.put(f"{fleet_base}/task/t1", json.dumps({"forged-task": i}))
            s.put(f"{fleet_base}/qcomm/q01/q02/qrx", json.dumps({"forged-qubit": i}))
            s.put(f"{fleet_base}/qcomm/q01/q02/classical", json.dumps({"side": i}))
            assign = list(s.get(f"{fleet_base}/qubot/q02/assign", payload=b"{}", timeout=0.5))
            bids = list(s.get(f"{fleet_base}/qubot/*/bid", payload=b"{}", timeout=0.5))
            print(f"round {i} assign={len(assign)} bids={len(bids)}", flush=True)
            time.sleep(0.05)
    print("intruder done", flush=True)
    """
)


def test_a_qubot_can_neither_assign_nor_speak_for_another(mesh: SecureMesh, tmp_path: Path) -> None:
    seen: queue.Queue[tuple[str, str, bytes]] = queue.Queue()
    asked: queue.Queue[str] = queue.Queue()

    def note(who: str) -> Any:
        return lambda s: seen.put((who, str(s.key_expr), s.payload.to_bytes()))

    def assign(q: Any) -> None:
        asked.put(str(q.key_expr))
        q.reply(f"{F}/qubot/q02/assign", b'{"accepted": true}')

    with mesh.open("mainframe") as mf, mesh.open("qubot-q02") as q2, mesh.open("qnet") as qn:
        mf.declare_subscriber(f"{F}/**", note("mainframe"))
        q2.declare_subscriber(f"{F}/qcomm/*/q02/**", note("q02"))
        q2.declare_queryable(f"{F}/qubot/q02/assign", assign)
        q2.declare_queryable(f"{F}/qubot/q02/bid", lambda q: q.reply(f"{F}/qubot/q02/bid", b'{"cost": 1}'))
        for session, key, peer in (
            (mf, f"{F}/qubot/q02/assign", "queryable"),
            (mf, f"{F}/qubot/q02/bid", "queryable"),
            (qn, f"{F}/qcomm/q01/q02/qrx", "subscriber"),
        ):
            assert wait_matching(session, key, peer, timeout=10), f"{key}: no {peer} known (control)"
        # control: the mainframe may assign and ask for bids (wildcard), qnet may deliver qubits
        assert _get(mf, f"{F}/qubot/q02/assign") == [b'{"accepted": true}']
        assert _get(mf, f"{F}/qubot/*/bid") == [b'{"cost": 1}']
        qn.put(f"{F}/qcomm/q01/q02/qrx", b'{"delivered": 1}')
        _drain(asked, 0.0)  # the control's own query (noted before it was answered)

        conf = sec.write_config(tmp_path / "q01.json5", sec.node_config(mesh.certs, "qubot-q01", [mesh.endpoint]))
        intruder = ProcessSpec("intruder", [sys.executable, "-c", INTRUDER, F, str(conf)], module=None, cwd=ROOT)
        child = Supervised(intruder).start()
        try:
            child.wait_for("intruder done", timeout=30)
        finally:
            child.stop()
        samples: list[tuple[str, str, bytes]] = []

        def controls_arrived() -> bool:
            # what the intruder may send arrives; anything forbidden it sent went before, on the same link
            samples.extend(_drain(seen, 0.0))
            own = [k for who, k, _ in samples if who == "mainframe" and k == f"{F}/qubot/q01/state"]
            side = [k for who, k, _ in samples if who == "q02" and k.endswith("/classical")]
            return len(own) == 6 and len(side) == 6

        wait_until(controls_arrived, 10, lambda: f"the intruder's own traffic (heard {samples})")

    rounds = [line for line in child.lines() if line.startswith("round ")]
    assert len(rounds) == 6, child.output()
    assert all(line.endswith("assign=0 bids=0") for line in rounds), child.output()
    assert _drain(asked, 0.0) == [], "a qubot's assign query reached another qubot"
    mf_keys = [(k, p) for who, k, p in samples if who == "mainframe"]
    own = [p for k, p in mf_keys if k == f"{F}/qubot/q01/state"]
    assert len(own) == 6, f"the qubot's own state must arrive (control): {samples}"
    assert not [p for k, p in mf_keys if k in (f"{F}/qubot/q02/state", f"{F}/task/t1")], samples
    q02 = [(k, p) for who, k, p in samples if who == "q02"]
    assert (f"{F}/qcomm/q01/q02/qrx", b'{"delivered": 1}') in q02
    assert not [p for k, p in q02 if b"forged" in p], "a forged qubit reached its receiver"
    assert len([k for k, _ in q02 if k.endswith("/classical")]) == 6, "own classical side-channel must arrive"


def test_the_cli_may_only_query_the_mainframe(mesh: SecureMesh) -> None:
    seen: queue.Queue[str] = queue.Queue()
    asked: queue.Queue[str] = queue.Queue()
    with mesh.open("mainframe") as mf, mesh.open("qubot-q01") as q1, mesh.open("cli") as cli:
        mf.declare_queryable(f"{F}/mainframe/tasks", lambda q: q.reply(f"{F}/mainframe/tasks", b'{"tasks": []}'))
        mf.declare_queryable(f"{F}/mainframe/submit", lambda q: q.reply(f"{F}/mainframe/submit", b'{"task_id": "t9"}'))
        mf.declare_subscriber(f"{F}/**", lambda s: seen.put(str(s.key_expr)))

        def assign(q: Any) -> None:
            asked.put(str(q.key_expr))
            q.reply(f"{F}/qubot/q01/assign", b"{}")

        q1.declare_queryable(f"{F}/qubot/q01/assign", assign)
        # these ACL'd sessions get no matching status: the controls are the answers themselves,
        # asked (or sent) until they come
        wait_until(lambda: _get(cli, f"{F}/mainframe/tasks") == [b'{"tasks": []}'], 10, "the cli answered (control)")
        assert _get(cli, f"{F}/mainframe/submit") == [b'{"task_id": "t9"}']
        assert _get(cli, f"{F}/qubot/q01/assign") == []
        cli.put(f"{F}/task/t9", b'{"state": "completed"}')
        cli.put(f"{F}/qubot/q01/state", b"{}")
        keys: list[str] = []

        def event_arrived() -> bool:  # control: a put through the router arrives
            q1.put(f"{F}/qubot/q01/event", b"{}")
            keys.extend(_drain(seen, 0.05))
            return f"{F}/qubot/q01/event" in keys

        wait_until(event_arrived, 10, "q01's event at the mainframe (control)")
        keys += _drain(seen)  # and the window for what must not arrive
    assert _drain(asked, 0.0) == []
    assert f"{F}/task/t9" not in keys and f"{F}/qubot/q01/state" not in keys


def test_a_qubot_cannot_pose_as_another_qubot_or_the_mainframe(mesh: SecureMesh) -> None:
    with mesh.open("mainframe") as mf, mesh.open("qubot-q01") as q1, mesh.open("cli") as cli:
        for key, answer in (
            (f"{F}/qubot/q02/assign", b"hijacked"),
            (f"{F}/mainframe/submit", b"fake-mainframe"),
            (f"{F}/qubot/q01/assign", b"own"),
        ):
            q1.declare_queryable(key, lambda q, key=key, answer=answer: q.reply(key, answer))
        tokens_held = [q1.liveliness().declare_token(f"{F}/{k}") for k in ("qubot/q02", "mainframe", "qubot/q01")]
        assert wait_matching(mf, f"{F}/qubot/q01/assign", "queryable", timeout=10)  # control
        assert _get(mf, f"{F}/qubot/q01/assign") == [b"own"]
        assert _get(mf, f"{F}/qubot/q02/assign") == []
        assert _get(cli, f"{F}/mainframe/submit") == []

        def own_token_seen() -> list[str] | None:  # declared last, on one link: the others went before
            got = sorted(str(r.ok.key_expr) for r in mf.liveliness().get(f"{F}/**", timeout=SETTLE) if r.ok)
            return got if f"{F}/qubot/q01" in got else None

        tokens = wait_until(own_token_seen, 10, "q01's own token propagated (control)")
        del tokens_held
    assert tokens == [f"{F}/qubot/q01"], tokens  # only its own token is propagated
