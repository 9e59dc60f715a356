"""`qubot-fleet record` as a real process recording a real (stand-in) fleet over a router."""

from __future__ import annotations

import json
import signal
import threading
import time
from collections import Counter
from pathlib import Path

import small_mcap
from mcap.reader import make_reader
from recorder_harness import FLEET, QUBOTS, STATES, record_fleet, wait_flushed

from qubot_fleet.recording.channels import route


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

    families: Counter[str] = Counter()  # one channel per key family: task records share one
    for key, n in sent.items():
        raw = key.endswith("/state") and key.startswith(f"qf/{FLEET}/qubot/q01")
        families[route(FLEET, key).topic] += n - 1 if raw else n  # the one raw payload went beside it
    for topic, n in families.items():
        assert len(by_topic.get(topic, [])) == n, topic
    for q in range(1, QUBOTS + 1):
        key = f"qf/{FLEET}/qubot/q{q:02d}/state"
        assert [msg.sequence for _, _, msg in by_topic[key]] == list(range(1, STATES + 1))  # the SDK's, no gap
        assert [json.loads(msg.data)["seq"] for _, _, msg in by_topic[key]] == list(range(STATES))
        assert all(json.loads(msg.data)["stamp_ns"] <= msg.log_time == msg.publish_time for _, _, msg in by_topic[key])
    assert len(by_topic[f"qf/{FLEET}/undecodable"]) == 1
    for topic, items in by_topic.items():
        role = items[0][1].metadata.get("role")
        if role in ("sample", "liveliness", "foxglove"):
            assert items[0][0] is not None and items[0][0].encoding == "jsonschema", topic
    live = [json.loads(msg.data) for _, _, msg in by_topic[f"qf/{FLEET}/liveliness"]]
    qubot_live = Counter((c["key"], c["kind"]) for c in live if "/qubot/" in c["key"])
    assert qubot_live == Counter(
        {(f"qf/{FLEET}/qubot/q{q:02d}", k): 1 for q in range(1, QUBOTS + 1) for k in ("put", "delete")}
    )
    # At 20 Hz a qubot is drawn at most every 100 ms; its last position is always drawn.
    scenes = [json.loads(msg.data) for _, _, msg in by_topic["/foxglove/scene"]]
    assert len(scenes) >= QUBOTS  # from the latest state of each, 10 times a second
    for q in range(1, QUBOTS + 1):
        last = json.loads(by_topic[f"qf/{FLEET}/qubot/q{q:02d}/state"][-1][2].data)["cell"]
        drawn = [
            e["spheres"][0]["pose"]["position"] for s in scenes for e in s["entities"] if e["id"] == f"qubot/q{q:02d}"
        ]
        assert drawn and (drawn[-1]["x"], -drawn[-1]["y"]) == (last[1], last[0])

    # An independent reader sees the same messages per channel.
    ours = {topic: len(items) for topic, items in by_topic.items()}
    theirs: Counter[str] = Counter()
    with open(out, "rb") as f:
        for _schema, channel, _message in small_mcap.read_message(f):
            theirs[channel.topic] += 1
    assert dict(theirs) == ours


def test_record_real_qubots_navigating(procs, router, session, tmp_path: Path, capsys) -> None:
    """Two real `qubot-fleet qubot` processes; one is assigned a navigate task by hand."""
    from qubot_fleet.cli import main
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.mesh import rpc

    keys = Keys("real")
    out = tmp_path / "real.mcap"
    rec = procs.start("record", "--fleet", "real", "--out", str(out), *router.mesh_args, name="record")
    rec.wait_for("recorder ready")
    bots = {
        q: procs.start(
            "qubot",
            "--id",
            q,
            "--fleet",
            "real",
            "--start",
            "4,4",
            "--rate",
            "20",
            "--seed",
            str(i),
            "--traffic",  # no mainframe here, so no traffic schedule: each qubot alone on the map
            "off",
            *router.mesh_args,
            name=q,
        )
        for i, q in enumerate(("q01", "q02"))
    }
    for q, child in bots.items():
        child.wait_for(f"qubot {q} ready")
    done = threading.Event()
    watch = session.declare_subscriber(
        keys.qubot_event("q01"), lambda s: b'"completed"' in s.payload.to_bytes() and done.set()
    )
    now = m.now_ns()
    task = m.TaskRecord(
        task_id="nav1",
        request_id="r-nav1",
        kind="navigate",
        params={"goal": [8, 8]},
        state="queued",
        created_ns=now,
        updated_ns=now,
    )
    deadline = time.monotonic() + 10
    while True:  # until q01's queryable is reachable from here
        try:
            ack = rpc.call(session, keys.qubot_assign("q01"), m.Ack, m.Assignment(task=task, attempt=1), timeout=1.0)
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
    assert ack.accepted
    assert done.wait(20), "q01 did not complete the navigate task"
    watch.undeclare()
    for child in bots.values():
        child.signal(signal.SIGTERM)
    for child in bots.values():
        assert child.wait_exit(10) == 0
    # their tokens' ends (after everything else they sent) are in the file: now stop the recorder
    wait_flushed(out, {"qf/real/liveliness": 4}, timeout=10)
    rec.signal(signal.SIGTERM)  # SIGTERM finishes the file as SIGINT does
    rec.wait_for("recorder finished", timeout=15)
    assert rec.proc.wait(10) == 0

    with open(out, "rb") as f:
        reader = make_reader(f)
        by_topic: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            by_topic.setdefault(channel.topic, []).append((schema, channel, message))
    for q in bots:
        seqs = [json.loads(msg.data)["seq"] for _, _, msg in by_topic[f"qf/real/qubot/{q}/state"]]
        assert len(seqs) >= 20 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # no gap
    cells = {tuple(json.loads(msg.data)["cell"]) for _, _, msg in by_topic["qf/real/qubot/q01/state"]}
    events = [json.loads(msg.data)["event"] for _, _, msg in by_topic["qf/real/qubot/q01/event"]]
    # It walked the 24 moves to the goal: 25 cells, or 24 when the assignment reached it
    # before its first tick (its first state, seq 0, is then already one move on).
    first = json.loads(by_topic["qf/real/qubot/q01/state"][0][2].data)
    assert first["seq"] == 0 and (8, 8) in cells and len(cells) >= (24 if first["cell"] != [4, 4] else 25)
    assert events[0] == "accepted" and events[-1] == "completed"
    for topic, items in by_topic.items():
        if items[0][1].metadata.get("role") == "sample":
            assert items[0][0] is not None and items[0][0].encoding == "jsonschema", topic
    live = Counter(
        (c["key"], c["kind"]) for c in (json.loads(msg.data) for _, _, msg in by_topic["qf/real/liveliness"])
    )
    for q in bots:
        assert live[(f"qf/real/qubot/{q}", "put")] == 1 and live[(f"qf/real/qubot/{q}", "delete")] == 1
    capsys.readouterr()
    assert main(["replay", "tasks", str(out), "--json"]) == 0
    lives = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    nav = next(t for t in lives if t["task_id"] == "nav1")
    assert nav["state"] == "completed" and nav["qubot"] == "q01"
    theirs: Counter[str] = Counter()
    with open(out, "rb") as f:
        for _schema, channel, _message in small_mcap.read_message(f):
            theirs[channel.topic] += 1
    assert dict(theirs) == {topic: len(items) for topic, items in by_topic.items()}
