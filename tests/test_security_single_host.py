"""The deploy tooling's secure fleet on one host shows its robots (real processes).

`deploy certs` and `deploy configs` as deploy/README.md says, then the router, the
mainframe (recording, with the live view), a recorder process and two qubots, each with
its `-c` file. Every qubot's state, events and sensor readings must reach the
mainframe (`status`), both recordings and the Foxglove live view; and what the access
control forbids stays forbidden: no qubot speaks for another or reads another's data,
none writes its own traffic directives, the CLI reads no sensors and writes nothing.
"""

from __future__ import annotations

import asyncio
import json
import queue
import signal
import time
from pathlib import Path
from typing import Any

import pytest
import websockets
from conftest import Processes, free_port, run_cli
from foxglove_ws import SUBPROTOCOL, FoxgloveClient
from mcap.reader import make_reader

pytest.importorskip("cryptography")
pytestmark = pytest.mark.slow

QUBOTS = {"q01": ("0,0", "0,1;0,2;0,3"), "q02": ("12,12", "12,11;12,10;12,9")}
F = "qf/default"
KINDS = ("state", "event", "sensor/squid")


def _open(cfg: Path, name: str) -> Any:
    import zenoh

    return zenoh.open(zenoh.Config.from_file(str(cfg / f"{name}.json5")))


def _heard(session: Any, keys: list[str]) -> tuple[queue.Queue[str], list[Any]]:
    got: queue.Queue[str] = queue.Queue()
    subs = [
        session.declare_subscriber(k, lambda s: got.put(f"{s.key_expr} {s.payload.to_bytes()[:40]!r}")) for k in keys
    ]
    return got, subs


def _drain(q: queue.Queue[str], wait: float) -> list[str]:
    time.sleep(wait)
    out = []
    while not q.empty():
        out.append(q.get())
    return out


def _topics(path: Path) -> set[str]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {c.topic for c in summary.channels.values()}


def test_a_secure_single_host_fleet_shows_its_robots(procs: Processes, tmp_path: Path) -> None:
    certs, cfg = tmp_path / "certs", tmp_path / "cfg"
    port, live_port = free_port(), free_port()
    assert run_cli("deploy", "certs", "--out", str(certs), "--qubots", *QUBOTS).returncode == 0
    made = run_cli(
        "deploy", "configs", "--certs", str(certs), "--out", str(cfg), "--qubots", *QUBOTS,
        "--listen", f"tls/127.0.0.1:{port}",
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    procs.start("router", "-c", str(cfg / "router.json5"), name="router").wait_for("router ready", timeout=30)
    mf_rec, rec_out = tmp_path / "mainframe.mcap", tmp_path / "recorder.mcap"
    mf = procs.start(
        "mainframe", "--db", str(tmp_path / "fleet.db"), "--record", str(mf_rec), "--map", "rooms_with_corridor",
        "--foxglove", f"127.0.0.1:{live_port}", "--foxglove-open-view", "-c", str(cfg / "mainframe.json5"),
        name="mainframe",
    )  # fmt: skip
    recorder = procs.start("record", "--out", str(rec_out), "-c", str(cfg / "recorder.json5"), name="recorder")
    mf.wait_for("mainframe ready", timeout=60)
    recorder.wait_for("recorder ready", timeout=60)
    for q, (start, _cells) in QUBOTS.items():
        procs.start("qubot", "--id", q, "--start", start, "--rate", "10", "-c", str(cfg / f"qubot-{q}.json5"), name=q)
    for q in QUBOTS:
        next(c for c in procs.children if c.spec.name == q).wait_for(f"qubot {q} ready", timeout=60)

    with _open(cfg, "mainframe") as watcher:
        everything, subs = _heard(watcher, [f"{F}/qubot/**"])
        for q, (_start, cells) in QUBOTS.items():  # a survey each: events and sensor readings
            cli = procs.start(
                "task", "submit", "survey", "--cells", cells, "--qubot", q, "--wait", "--wait-timeout", "60",
                "--wait-for-qubot", "20", "-c", str(cfg / "cli.json5"), name=f"cli-{q}",
            )  # fmt: skip
            cli.wait_for("completed", timeout=90)
        heard = _drain(everything, 1.0)
        for q in QUBOTS:
            for kind in KINDS:
                assert any(line.startswith(f"{F}/qubot/{q}/{kind} ") for line in heard), f"{q} {kind} not heard"

        status = run_cli("status", "-c", str(cfg / "cli.json5"))
        assert status.returncode == 0, status.stderr
        rows = {
            line.split()[0]: line.split()
            for line in status.stdout.splitlines()
            if line.split()[:1] in (["q01"], ["q02"])
        }
        assert set(rows) == set(QUBOTS) and all(r[1] == "idle" for r in rows.values()), status.stdout

        # The live view draws both qubots and carries their states, events and readings.
        async def scene() -> tuple[set[str], set[str]]:
            async with websockets.connect(f"ws://127.0.0.1:{live_port}", subprotocols=[SUBPROTOCOL]) as ws:
                c = FoxgloveClient(ws)
                await c.pump(lambda: "/foxglove/scene" in c.channels, 15)
                await c.subscribe("/foxglove/scene")
                seen: set[str] = set()

                def both() -> bool:
                    for _t, _ns, d in c.messages:
                        seen.update(e["id"] for e in json.loads(d).get("entities", []))
                    c.messages.clear()
                    return {f"qubot/{q}" for q in QUBOTS} <= seen

                await c.pump(both, 20)
                return seen, set(c.channels)

        async def scene_again() -> tuple[set[str], set[str]]:
            # a handshake cut short on a loaded machine (the server closed the connection
            # before its HTTP reply) is tried again, twice, before it counts
            for attempt in range(3):
                try:
                    return await scene()
                except (websockets.exceptions.InvalidMessage, websockets.exceptions.ConnectionClosed, OSError):
                    if attempt == 2:
                        raise
                    await asyncio.sleep(1.0)
            raise AssertionError("unreachable")

        drawn, channels = asyncio.run(scene_again())
        assert {f"qubot/{q}" for q in QUBOTS} <= drawn
        missing = [f"{F}/qubot/{q}/{k}" for q in QUBOTS for k in KINDS if f"{F}/qubot/{q}/{k}" not in channels]
        assert not missing, f"not in the live view: {missing}"

        # What the ACL forbids stays forbidden, while the fleet runs.
        with _open(cfg, "qubot-q01") as q01, _open(cfg, "cli") as cli_s:
            q01_reads, q01_subs = _heard(q01, [f"{F}/qubot/q02/**", f"{F}/qcomm/q02/**"])
            cli_reads, cli_subs = _heard(cli_s, [f"{F}/qubot/*/sensor/**"])
            time.sleep(0.5)
            for key in (f"{F}/qubot/q02/state", f"{F}/qubot/q02/event", f"{F}/qubot/q01/traffic", f"{F}/task/t9999"):
                q01.put(key, b'{"forged":"by q01"}')
            for key in (f"{F}/qubot/q01/state", f"{F}/task/t9999", f"{F}/mainframe/state"):
                cli_s.put(key, b'{"forged":"by cli"}')
            forged = [line for line in _drain(everything, 1.5) if "forged" in line]
            assert not forged, forged
            leaked = [line for line in _drain(q01_reads, 0.1) if "forged" not in line]  # its own puts come back locally
            assert not leaked, f"q01 read q02's keys: {leaked[:3]}"
            assert not _drain(cli_reads, 0.1), "the CLI read sensor readings"
            # The traffic keys: a qubot asks the schedule and hears its own directives only.
            queryable = watcher.declare_queryable(f"{F}/mainframe/traffic", lambda q: q.reply(q.key_expr, b'{"ok":1}'))
            directives, d_subs = _heard(q01, [f"{F}/qubot/q01/traffic", f"{F}/qubot/q02/traffic"])
            time.sleep(0.5)
            replies = [r.ok.payload.to_bytes() for r in q01.get(f"{F}/mainframe/traffic", timeout=5) if r.ok]
            assert replies == [b'{"ok":1}'], replies
            for q in QUBOTS:
                watcher.put(f"{F}/qubot/{q}/traffic", f'{{"directive":"{q}"}}'.encode())
            got = [line for line in _drain(directives, 1.0) if "forged" not in line]
            assert got == [f"{F}/qubot/q01/traffic " + repr(b'{"directive":"q01"}')], got
            queryable.undeclare()
            for s in q01_subs + cli_subs + d_subs:
                s.undeclare()
        for s in subs:
            s.undeclare()

    mf.signal(signal.SIGINT)
    recorder.signal(signal.SIGINT)
    assert mf.wait_exit(30) == 0 and recorder.wait_exit(30) == 0
    for path in (mf_rec, rec_out):
        topics = _topics(path)
        missing = [f"{F}/qubot/{q}/{k}" for q in QUBOTS for k in KINDS if f"{F}/qubot/{q}/{k}" not in topics]
        assert not missing, (path.name, missing)
