"""Recordings stay readable whatever peers send (real processes, real files).

A request nested 100,000 deep sent to the mainframe, a body on a key that takes none, a
sample as deep on a qcomm key; then a hand-made zstd bomb (a 33 KB file whose middle
chunk inflates to one 1 GiB message). Every reader (`replay info`, `cat`, `tasks`,
`export`, `recover`) must read the rest of each file under a memory limit far below
the bomb, say what it skipped, and `recover` must write a copy that reads back.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

import jsonschema
import pytest
from conftest import ROOT, Processes, Router, wait_until
from faults_harness import KEYS, observe, start_mainframe
from hostile_mcap import write_bomb
from mcap.reader import make_reader

from qubot_fleet.contract import messages as m
from qubot_fleet.mesh import rpc

pytestmark = [pytest.mark.slow, pytest.mark.long]

DEEP = 100_000
MEMORY_LIMIT = 800 << 20  # address space for a reader: under the bomb's 1 GiB, over what Python needs


def replay(*args: str, limit: int | None = MEMORY_LIMIT) -> subprocess.CompletedProcess[str]:
    prefix = ["prlimit", f"--as={limit}"] if limit else []
    cmd = [*prefix, sys.executable, "-m", "qubot_fleet", "replay", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=str(ROOT))


def deep(n: int) -> bytes:
    return b"[" * n + b"]" * n


def test_hostile_requests_and_samples_leave_the_recording_readable(
    procs: Processes, router: Router, session: object, tmp_path: Path
) -> None:
    rec_path = tmp_path / "run.mcap"
    mf = start_mainframe(procs, tmp_path / "f.db", router.mesh_args, record=rec_path)
    mf.wait_for("mainframe ready", timeout=60)
    # A raw "qubot" whose bids reply nests as deep: its token, and a thread answering (never in a callback).
    token = session.liveliness().declare_token(KEYS.qubot_token("q66"))  # type: ignore[attr-defined]
    bids = session.declare_queryable(KEYS.qubot_bids("q66"))  # type: ignore[attr-defined]
    answered = threading.Event()

    def answer() -> None:
        for query in bids.handler:
            query.reply(query.key_expr, b'{"auction":1,"qubot":"q66","bids":' + deep(DEEP) + b"}")
            query.drop()
            answered.set()

    threading.Thread(target=answer, daemon=True).start()
    heard, watch = observe(session)
    wait_until(lambda: any("q66" in s.qubots for s in heard.mainframe_states()), 20, "the mainframe seeing q66")
    nav = m.TaskRequest(request_id="nav", kind="navigate", params={"goal": [1, 1]})
    rpc.call(session, KEYS.mainframe_submit, m.TaskRecord, nav)
    assert answered.wait(20), "the mainframe never asked q66 for bids"
    bomb = b'{"request_id":"deep","kind":"navigate","params":' + deep(DEEP) + b"}"
    for key, body in ((KEYS.mainframe_submit, bomb), (KEYS.mainframe_tasks, b'{"x":' + deep(DEEP) + b"}")):
        replies = list(session.get(key, payload=body, timeout=5))  # type: ignore[attr-defined]
        assert replies, f"no answer on {key}"
    session.put("qf/default/qcomm/q01/q02/c", b'{"x":' + deep(DEEP) + b"}")  # type: ignore[attr-defined]
    wait_until(lambda: rpc.call(session, KEYS.mainframe_tasks, m.TaskList, timeout=5) is not None, 10, "the mainframe")
    mf.signal(signal.SIGTERM)
    mf.wait_exit(30)
    for sub in watch:
        sub.undeclare()
    bids.undeclare()
    token.undeclare()

    # What the mainframe recorded of the exchanges is bounded and valid against its channel's schema.
    digests: dict[str, int] = {}
    topics = ["qf/default/exchange/query", "qf/default/exchange/reply"]
    with open(rec_path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=topics):
            value = json.loads(message.data)
            jsonschema.validate(value, json.loads(schema.data))
            if isinstance(value["message"], dict) and "sha256" in value["message"]:
                digests[channel.topic] = digests.get(channel.topic, 0) + 1
                assert len(message.data) < 4096, len(message.data)
    assert digests.get(topics[0]) == 2, f"both hostile requests are recorded as digests: {digests}"
    assert digests.get(topics[1], 0) >= 1, f"the hostile bids reply is recorded as a digest: {digests}"

    for cmd in (["info"], ["tasks"], ["cat"], ["export", "--out", str(tmp_path / "csv")]):
        res = replay(*cmd, str(rec_path))
        assert res.returncode == 0, (cmd, res.stderr)
    res = replay("cat", str(rec_path))
    assert "PayloadDigest" in res.stdout and "qf/default/mainframe/submit/reply_err" in res.stdout
    assert "skipped: 1 message too-deep" in res.stderr, res.stderr  # the qcomm sample, counted

    out = tmp_path / "recovered.mcap"
    res = replay("recover", str(rec_path), str(out))
    assert res.returncode == 1 and "1 unreadable messages left out" in res.stdout, res.stdout + res.stderr
    again = replay("cat", str(out))
    assert again.returncode == 0 and "skipped" not in again.stderr, again.stderr


@pytest.mark.parametrize("form", ["finished", "unfinished", "lying"])
def test_a_zstd_bomb_costs_its_chunk_not_the_file(tmp_path: Path, form: str) -> None:
    path = tmp_path / f"{form}.mcap"
    size = write_bomb(path, summary=form != "unfinished", claim=100 if form == "lying" else None)
    assert size < 64 * 1024
    for args in (["info"], ["tasks"], ["cat"], ["cat", "--start", "0"], ["export", "--out", str(tmp_path / "x")]):
        res = replay(*args, str(path))
        assert res.returncode == 0, (args, res.stderr)
        assert "skipped: 1 chunk" in res.stdout + res.stderr, (args, res.stdout, res.stderr)
        if args[0] == "cat":
            assert '{"n":0}' in res.stdout and '{"n":2}' in res.stdout, res.stdout
    out = tmp_path / "recovered.mcap"
    res = replay("recover", str(path), str(out))
    assert res.returncode == 1 and "LOST DATA" in res.stdout and "recovered 2 messages" in res.stdout, res.stdout
    assert replay("cat", str(out)).stdout.count('{"n":') == 2
