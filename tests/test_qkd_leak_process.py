"""No key, and no digest of a key, in the recording or the logs of a real QKD run.

A router, a mainframe recording to MCAP, qnet (depolarizing, so error correction runs)
and two qubots, each its own process.  The test learns the keys the only way it can from
outside: each qubot writes its key store to a file in a folder named by
QUBOT_FLEET_TEST_KEY_DUMP (nodes.qkd_files, a test-only path).  Then every message of
every channel of the recording, and both qubots' logs, are scanned for the keys as hex,
as bit strings and as base64, for any 64-bit stretch of their hex, and for the first 16
hex characters of their SHA-256, SHA-1, MD5, BLAKE2b and BLAKE2s digests; the same for
the pre-shared secret and the bits kept from each run to authenticate the next.
"""

from __future__ import annotations

import base64
import hashlib
import json
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from faults_harness import submit_request

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc
from qubot_fleet.ops.lab import write_qkd_secrets
from qubot_fleet.ops.process import Ladder

pytestmark = pytest.mark.slow
KEYS = Keys("default")
DIGESTS = ("sha256", "sha1", "md5", "blake2b", "blake2s")


def needles(key: bytes, bits: int) -> dict[str, str]:
    """Every form of a key the scan looks for, lower case, with what it is."""
    bit_string = "".join(str(b) for b in np.unpackbits(np.frombuffer(key, dtype=np.uint8))[:bits])
    hexed = key.hex()
    found = {"hex": hexed, "bits": bit_string, "base64": base64.b64encode(key).decode().rstrip("=").lower()}
    found["base64url"] = base64.urlsafe_b64encode(key).decode().rstrip("=").lower()
    for i in range(0, len(hexed) - 15, 2):
        found[f"hex[{i}:{i + 16}]"] = hexed[i : i + 16]
    inputs = {
        "bytes": key,
        "bytes+length": key + bits.to_bytes(8, "big"),  # the old key_digest's input
        "hex": hexed.encode(),
        "bits": bit_string.encode(),
    }
    for name in DIGESTS:
        for what, data in inputs.items():
            found[f"{name}({what})"] = hashlib.new(name, data).hexdigest()[:16]
    return found


def scan(blob: str, key: bytes, bits: int) -> list[str]:
    return [what for what, needle in needles(key, bits).items() if needle.lower() in blob]


def test_the_scan_would_find_a_key_or_its_digest() -> None:
    key = bytes(range(19))
    assert scan(f"x{key.hex()}y", key, 150) and "hex" in scan(key.hex(), key, 150)
    planted = "digest " + hashlib.sha256(key + (150).to_bytes(8, "big")).hexdigest()[:16]
    assert scan(planted, key, 150) == ["sha256(bytes+length)"]
    assert "base64" in scan(base64.b64encode(key).decode().lower(), key, 150)
    assert scan("nothing here", key, 150) == []


def _read(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def wait_task(session, task_id: str, timeout: float = 120) -> m.TaskRecord:
    deadline = time.monotonic() + timeout
    while True:
        rec = rpc.call(session, KEYS.mainframe_task(task_id), m.TaskRecord, timeout=5)
        if rec.state in m.FINAL_STATES:
            return rec
        assert time.monotonic() < deadline, f"{task_id} still {rec.state} after {timeout} s"
        time.sleep(0.1)


def test_no_key_nor_digest_in_the_recording_or_the_logs(procs, router, session, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    dump = tmp_path / "keys"
    dump.mkdir()
    record = tmp_path / "fleet.mcap"
    mainframe = procs.start(
        "mainframe", "--db", str(tmp_path / "fleet.db"), "--record", str(record), *router.mesh_args, name="mainframe"
    )
    qnet = procs.start("qnet", "--depolarize", "0.02", "--seed", "3", *router.mesh_args, name="qnet")
    env = {"QUBOT_FLEET_TEST_KEY_DUMP": str(dump)}
    secret = write_qkd_secrets(tmp_path / "qkd-secrets.json", ["q01", "q02"])
    qubots = {
        q: procs.start(
            "qubot",
            "--id",
            q,
            "--rate",
            "50",
            "--seed",
            str(i),
            "--qkd-secret",
            str(secret),
            *router.mesh_args,
            name=q,
            env=env,
        )
        for i, q in enumerate(("q01", "q02"))
    }
    mainframe.wait_for("mainframe ready", timeout=30)
    qnet.wait_for("qnet ready", timeout=30)
    for q, child in qubots.items():
        child.wait_for(f"qubot {q} ready", timeout=30)

    results = []
    seen: list[tuple[bytes, int]] = []  # every key the two qubots held, with its length in bits
    for _ in range(2):  # the second run renews the key under the first
        req = m.TaskRequest(request_id=uuid.uuid4().hex, kind="qkd", params={"peer": "q02", "bits": 16384}, qubot="q01")
        rec = submit_request(session, req)
        done = wait_task(session, rec.task_id)
        assert done.state == "completed", (done.error, qubots["q01"].output()[-3000:])
        assert done.result is not None and not done.result["aborted"], done.result
        results.append(done.result)
        # both qubots hold the key of this run (their dumps), and it is the same key
        deadline = time.monotonic() + 10
        while True:
            held = {q: _read(dump / f"{q}.json") for q in qubots}
            a, b = held["q01"].get("keys", {}).get("q02", {}), held["q02"].get("keys", {}).get("q01", {})
            if a.get("key_id") == b.get("key_id") == done.result["key_id"]:
                break
            assert time.monotonic() < deadline, held
            time.sleep(0.1)
        assert a == b and a["bits"] == done.result["key_length"] > 0
        seen.append((bytes.fromhex(a["hex"]), a["bits"]))
        assert held["q01"]["auth"]["q02"] == held["q02"]["auth"]["q01"]  # the same bits kept on both
    assert seen[0] != seen[1]
    # the pre-shared secret and the bits kept from each run to authenticate the next are key
    # material too: scan for them as well
    segments = held["q01"]["auth"]["q02"]
    assert [s["segment"] for s in segments] == ["psk", results[0]["key_id"], results[1]["key_id"]]
    seen += [(bytes.fromhex(s["hex"]), s["bits"]) for s in segments]

    mainframe.stop(Ladder.of(15.0))  # the recording is finished on a clean stop
    parts: list[bytes] = []
    with open(record, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages():
            parts.append(channel.topic.encode())
            parts.append(message.data)
    assert len(parts) > 100
    blob = b"\n".join(parts).decode("utf-8", errors="replace").lower()
    assert "bb84.pa" in blob and "bb84.ask" in blob  # the conversation is in the recording
    logs = "\n".join(c.output() for c in qubots.values()).lower()
    for key, bits in seen:
        assert scan(blob, key, bits) == [], "key material in the recording"
        assert scan(logs, key, bits) == [], "key material in a qubot's log"
        for res in results:
            assert scan(json.dumps(res).lower(), key, bits) == [], "key material in a task result"
