"""The Foxglove live view obeys the deployment's security (real processes, a real client).

Read-only unless the operator enables calls with a token; a call without the token is
refused, logged and recorded with its origin, and runs nothing; the token is never
recorded; off loopback only over TLS; on a secure mesh only when the operator accepts
an unauthenticated view.
"""

from __future__ import annotations

import asyncio
import json
import ssl
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import websockets
from conftest import ROOT, Processes, Router, free_port, run_cli
from foxglove_ws import SUBPROTOCOL, FoxgloveClient

pytestmark = pytest.mark.slow

TOKEN = "fleet-operator-token-0123456789"


def _token_file(folder: Path, mode: int = 0o600) -> Path:
    path = folder / "foxglove.token"
    path.write_text(TOKEN + "\n")
    path.chmod(mode)
    return path


def _mainframe(procs: Processes, folder: Path, mesh: list[str], port: int, *extra: str) -> Any:
    return procs.start(
        "mainframe", "--db", str(folder / "f.db"), "--record", str(folder / "f.mcap"),
        "--foxglove", f"127.0.0.1:{port}", *extra, *mesh, name="mainframe",
    )  # fmt: skip


def _refused(*argv: str) -> str:
    res = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", *argv], capture_output=True, text=True, timeout=60, cwd=str(ROOT)
    )
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    return lines[0]


async def _services(url: str, wait: float = 3.0, **kw: Any) -> FoxgloveClient:
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], **kw) as ws:
        c = FoxgloveClient(ws)
        await c.pump(lambda: "qf/default/mainframe/state" in c.channels, 20)
        try:
            await c.pump(lambda: bool(c.services), wait)
        except AssertionError:
            pass  # none advertised
        return c


def test_the_live_view_is_read_only_by_default(procs: Processes, router: Router, tmp_path: Path) -> None:
    port = free_port()
    mf = _mainframe(procs, tmp_path, router.mesh_args, port)
    line = mf.wait_for("foxglove live view at", timeout=60)
    assert "read-only" in line
    client = asyncio.run(_services(f"ws://127.0.0.1:{port}"))
    assert not client.services, f"calls offered without credentials: {sorted(client.services)}"


def test_calls_need_the_token_and_are_recorded_with_their_origin(
    procs: Processes, router: Router, tmp_path: Path
) -> None:
    port = free_port()
    mf = _mainframe(procs, tmp_path, router.mesh_args, port, "--foxglove-token-file", str(_token_file(tmp_path)))
    mf.wait_for("mainframe ready", timeout=60)
    request = {"request_id": "fx-1", "kind": "navigate", "params": {"goal": [8, 8]}}

    async def calls() -> tuple[str, dict[str, Any]]:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
            c = FoxgloveClient(ws)
            await c.pump(lambda: {"submit", "cancel", "retry"} <= set(c.services), 20)
            with pytest.raises(AssertionError, match="refused: no valid token"):
                await c.call("submit", {**request, "token": "guess-" + TOKEN[6:]}, 1)
            with pytest.raises(AssertionError, match="refused: no valid token"):
                await c.call("cancel", {"task_id": "t0001"}, 2)
            c.token = TOKEN
            record = await c.call("submit", request, 3)
            return c.failures[1], record

    _failure, record = asyncio.run(calls())
    assert record["request_id"] == "fx-1" and record["task_id"].startswith("t0001-")
    listing = run_cli("task", "list", "--json", *router.mesh_args)
    assert listing.returncode == 0 and listing.stdout.count('"task_id"') == 1, listing.stdout  # the refused ran nothing
    output = mf.output()
    assert "submit call 1 from Foxglove client" in output and "refused: no valid token" in output
    assert "submit call 3 from Foxglove client" in output and "allowed" in output
    mf.signal(2)
    assert mf.wait_exit(30) == 0
    cat = run_cli("replay", "cat", "--json", str(tmp_path / "f.mcap"))
    assert cat.returncode == 0
    assert "submit call 1 from Foxglove client" in cat.stdout and "refused" in cat.stdout
    assert "cancel call 2 from Foxglove client" in cat.stdout
    assert TOKEN not in cat.stdout and TOKEN[6:] not in cat.stdout, "a token was recorded"
    assert TOKEN not in output


def test_a_readable_token_file_and_an_open_bind_without_tls_are_refused(router: Router, tmp_path: Path) -> None:
    loose = _token_file(tmp_path, 0o644)
    mesh = router.mesh_args
    line = _refused(
        "mainframe", "--db", str(tmp_path / "a.db"), "--foxglove", "8765", "--foxglove-token-file", str(loose), *mesh
    )
    assert "readable by others" in line
    line = _refused("mainframe", "--db", str(tmp_path / "b.db"), "--foxglove", f"0.0.0.0:{free_port()}", *mesh)
    assert "needs --foxglove-tls" in line
    line = _refused("record", "--out", str(tmp_path / "r.mcap"), "--foxglove", f"0.0.0.0:{free_port()}", *mesh)
    assert "needs --foxglove-tls" in line


def test_on_a_secure_mesh_the_view_needs_consent_and_tls_works(procs: Processes, tmp_path: Path) -> None:
    pytest.importorskip("cryptography")
    certs, cfg, port = tmp_path / "certs", tmp_path / "cfg", free_port()
    assert run_cli("deploy", "certs", "--out", str(certs), "--qubots", "q01").returncode == 0
    made = run_cli("deploy", "configs", "--certs", str(certs), "--out", str(cfg), "--qubots", "q01",
                   "--listen", f"tls/127.0.0.1:{port}")  # fmt: skip
    assert made.returncode == 0, made.stderr
    procs.start("router", "-c", str(cfg / "router.json5"), name="router").wait_for("router ready", timeout=30)
    secure = ["-c", str(cfg / "mainframe.json5")]
    line = _refused("mainframe", "--db", str(tmp_path / "a.db"), "--foxglove", str(free_port()), *secure)
    assert "secure mesh" in line and "--foxglove-open-view" in line
    line = _refused("record", "--out", str(tmp_path / "r.mcap"), "--foxglove", str(free_port()),
                    "-c", str(cfg / "recorder.json5"))  # fmt: skip
    assert "secure mesh" in line

    live = free_port()
    tls = ["--foxglove-tls", str(certs / "mainframe.pem"), str(certs / "mainframe.key")]
    mf = _mainframe(procs, tmp_path, secure, live, "--foxglove-open-view", *tls)
    assert "wss://127.0.0.1" in mf.wait_for("foxglove live view at", timeout=60)
    context = ssl.create_default_context(cafile=str(certs / "ca.pem"))
    client = asyncio.run(_services(f"wss://localhost:{live}", ssl=context))
    assert "qf/default/mainframe/state" in client.channels and not client.services
    with pytest.raises((OSError, websockets.exceptions.InvalidMessage, websockets.exceptions.InvalidHandshake)):
        asyncio.run(_services(f"ws://127.0.0.1:{live}", wait=0.5))  # plain ws is not served
    json.dumps(client.server_info)
