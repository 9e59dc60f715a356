"""`qubot-fleet record` as a real process recording a real (stand-in) fleet over a router."""

from __future__ import annotations

import json
import signal
import sys
from collections import Counter
from pathlib import Path

import small_mcap
from mcap.reader import make_reader

from conftest import ROOT, Child

FLEET = "rec"
QUBOTS, STATES, RATE = 3, 30, 20.0


def start_pub(router, n_qubots: int = QUBOTS, n_states: int = STATES, rate: float = RATE, fleet: str = FLEET) -> Child:
    return Child([sys.executable, str(ROOT / "tests" / "recorder_fleet_pub.py"), fleet, router.endpoint,
                  str(n_qubots), str(n_states), str(rate)], "pub")


def pub_counts(pub: Child) -> dict[str, int]:
    line = pub.wait_for("pub done", timeout=30)
    pub.proc.wait(10)
    return json.loads(line.split("pub done ", 1)[1])


def record_fleet(procs, router, out: Path, **kw) -> tuple[Child, dict[str, int]]:
    """Record the stand-in fleet to `out`; returns the finished recorder and what was sent."""
    rec = procs.start("record", "--fleet", FLEET, "--out", str(out), "--world", "rooms_with_corridor",
                      *router.mesh_args, name="record")
    rec.wait_for("recorder ready", timeout=20)
    pub = start_pub(router, **kw)
    try:
        sent = pub_counts(pub)
    finally:
        pub.stop()
    rec.signal(signal.SIGINT)
    rec.wait_for("recorder finished", timeout=15)
    assert rec.proc.wait(10) == 0
    return rec, sent


def test_record_a_fleet_every_seq_every_schema(procs, router, tmp_path: Path) -> None:
    out = tmp_path / "fleet.mcap"
    rec, sent = record_fleet(procs, router, out)
    assert "undecodable=1" in rec.wait_for("recorder finished")

    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # a clean finish
        by_topic: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            by_topic.setdefault(channel.topic, []).append((schema, channel, message))
        meta = {md.name: md.metadata for md in reader.iter_metadata()}
        atts = [a.name for a in reader.iter_attachments()]
    assert meta["qubot-fleet"]["fleet"] == FLEET and meta["qubot-fleet"]["config.source"] == "qubot-fleet record"
    assert atts == ["world/rooms_with_corridor.txt"]

    for key, n in sent.items():
        got = by_topic.get(key, [])
        if key.endswith("/state") and key.startswith(f"qf/{FLEET}/qubot/q01"):
            assert len(got) == n - 1  # the one raw payload went beside it
        else:
            assert len(got) == n, key
    for q in range(1, QUBOTS + 1):
        key = f"qf/{FLEET}/qubot/q{q:02d}/state"
        assert [msg.sequence for _, _, msg in by_topic[key]] == list(range(STATES))  # no gap
        assert [json.loads(msg.data)["seq"] for _, _, msg in by_topic[key]] == list(range(STATES))
        assert all(msg.publish_time == json.loads(msg.data)["stamp_ns"] <= msg.log_time for _, _, msg in by_topic[key])
    assert len(by_topic[f"qf/{FLEET}/qubot/q01/state/undecodable"]) == 1
    for topic, items in by_topic.items():
        role = items[0][1].metadata.get("role")
        if role in ("sample", "liveliness", "foxglove"):
            assert items[0][0] is not None and items[0][0].encoding == "jsonschema", topic
    live = [json.loads(msg.data) for _, _, msg in by_topic[f"qf/{FLEET}/liveliness"]]
    qubot_live = Counter((c["key"], c["kind"]) for c in live if "/qubot/" in c["key"])
    assert qubot_live == Counter({(f"qf/{FLEET}/qubot/q{q:02d}", k): 1 for q in range(1, QUBOTS + 1) for k in ("put", "delete")})
    assert len(by_topic["/foxglove/scene"]) >= QUBOTS * STATES

    # An independent reader sees the same messages per channel.
    ours = {topic: len(items) for topic, items in by_topic.items()}
    theirs: Counter[str] = Counter()
    with open(out, "rb") as f:
        for _schema, channel, _message in small_mcap.read_message(f):
            theirs[channel.topic] += 1
    assert dict(theirs) == ours
