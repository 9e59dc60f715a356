"""The Recorder in process (no mesh): family layout, schemas, never overwriting, splitting, flushing."""

from __future__ import annotations

import json
import threading
import time
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
import small_mcap
from conftest import wait_until
from mcap.reader import make_reader
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.nodes.recorder import Recorder
from qubot_fleet.recording.reader import Recording
from qubot_fleet.recording.sdkfile import RecordingError
from qubot_fleet.world.grid import load_world

KEY = "qf/default/qubot/q01/state"
T = 1_700_000_000_000_000_000


def _state(seq: int, stamp: int, cell: tuple[int, int] = (4, 4)) -> m.QubotState:
    return m.QubotState(id="q01", seq=seq, stamp_ns=stamp, cell=cell, status="busy", task_id="t-1", goal=(8, 8))


def _task(n: int, state: str = "queued", qubot: str | None = None) -> m.TaskRecord:
    return m.TaskRecord(
        task_id=f"t{n:04d}",
        request_id=f"r{n}",
        kind="navigate",
        params={"goal": [8, 8]},
        state=state,  # type: ignore[arg-type]
        qubot=qubot,
        created_ns=T,
        updated_ns=T + n,
    )


def _read(path: Path) -> tuple[dict, list]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(ch.topic, sc, msg) for sc, ch, msg in reader.iter_messages()]
        meta = {md.name: md.metadata for md in reader.iter_metadata()}
        atts = {a.name: a.data for a in reader.iter_attachments()}
    return {"summary": summary, "meta": meta, "atts": atts}, msgs


def _validate_all(path: Path) -> int:
    """Every JSON message against its channel's schema, read with small-mcap; the count."""
    n = 0
    validators: dict[int, jsonschema.protocols.Validator] = {}
    with open(path, "rb") as f:
        for schema, channel, msg in small_mcap.read_message(f):
            if channel.message_encoding != "json" or schema is None or not schema.data:
                continue
            if schema.id not in validators:
                body = json.loads(schema.data)
                validators[schema.id] = jsonschema.validators.validator_for(body)(body)
            validators[schema.id].validate(json.loads(bytes(msg.data)))
            n += 1
    return n


def _traffic(rec: Recorder, world_qubots: int = 3, tasks: int = 40) -> None:
    """A fleet's conversation: states, sensors, events, task records and the exchanges around them."""
    for n in range(tasks):
        q = f"q{n % world_qubots + 1:02d}"
        t = _task(n)
        rec.record_exchange(
            "qf/default/mainframe/submit",
            encode(m.TaskRequest(request_id=f"r{n}", kind="navigate", params={"goal": [8, 8]})),
            encode(t),
            True,
            T + n,
        )
        rec.record_sample(f"qf/default/task/{t.task_id}", encode(t), T + n)
        rec.record_exchange(
            f"qf/default/qubot/{q}/bid", encode(t), encode(m.Bid(task_id=t.task_id, qubot=q, cost=1.0)), True, T + n
        )
        rec.record_exchange(f"qf/default/mainframe/tasks/{t.task_id}", b"", encode(t), True, T + n)
        rec.record_exchange(
            f"qf/default/mainframe/tasks/{t.task_id}/cancel", b"", encode(m.ErrorReply(error="not-found")), False, T + n
        )
        done = _task(n, "completed", q)
        rec.record_sample(
            f"qf/default/qubot/{q}/event",
            encode(m.TaskEvent(task_id=t.task_id, qubot=q, attempt=1, event="completed", seq=n, stamp_ns=T + n)),
            T + n,
        )
        rec.record_sample(f"qf/default/task/{t.task_id}", encode(done), T + n + 1)
        s = m.QubotState(id=q, seq=n, stamp_ns=T + n, cell=(1, n % 5), status="busy")
        rec.record_sample(f"qf/default/qubot/{q}/state", encode(s), T + n)
        reading = m.SensorReading(
            qubot=q,
            sensor="squid",
            value=0.1 * n,
            stamp_ns=T + n,
            seq=n,
            cell=(1, 1),
            unit="V",
            field_t=1e-9,
            noise_t=1e-12,
        )
        rec.record_sample(f"qf/default/qubot/{q}/sensor/squid", encode(reading), T + n)


def test_family_layout_reads_back_per_key_and_validates(tmp_path: Path) -> None:
    world = load_world("rooms_with_corridor")
    path = tmp_path / "a.mcap"
    rec = Recorder(str(path), "default", {"config.db": "fleet.db"}, world=world)
    _traffic(rec)
    rec.record_sample(KEY, b"\xff not json", T + 100)
    rec.record_liveliness("qf/default/qubot/q01", "put", T + 10)
    stats = rec.stats()
    rec.close()
    assert stats["undecodable"] == 1 and stats["invalid"] == 0
    info, msgs = _read(path)
    summary = info["summary"]
    topics = {c.topic for c in summary.channels.values()}
    assert "qf/default/task" in topics and "qf/default/exchange/query" in topics
    assert not any("/t00" in topic for topic in topics)  # no channel per task
    assert summary.statistics.message_count == len(msgs)
    meta = info["meta"]["qubot-fleet"]
    assert (
        meta["fleet"] == "default"
        and meta["config.db"] == "fleet.db"
        and meta["contract_version"] == str(m.CONTRACT_VERSION)
    )
    assert info["atts"][f"world/{world.name}.txt"].decode() == world.text
    assert _validate_all(path) == sum(1 for _t, sc, msg in msgs if sc is not None and sc.data)

    with Recording(str(path)) as recording:  # expanded: one channel per key again, as the tools expect
        by_topic = Counter(item.channel.topic for item in recording.messages())
        types = {item.channel.topic: item.channel.type_name for item in recording.messages()}
    assert by_topic["qf/default/task/t0003"] == 2 and types["qf/default/task/t0003"] == "TaskRecord"
    assert types["qf/default/qubot/q01/bid/reply"] == "Bid"
    assert types["qf/default/mainframe/tasks/t0001/cancel/reply_err"] == "ErrorReply"
    assert types["qf/default/mainframe/submit/query"] == "TaskRequest"
    assert by_topic[KEY + "/undecodable"] == 1


def test_channels_of_a_500_task_run_are_bounded_by_the_fleet(tmp_path: Path) -> None:
    qubots = 3
    rec = Recorder(str(tmp_path / "many.mcap"), "default", {})
    _traffic(rec, qubots, tasks=500)
    rec.record_sample(
        "qf/default/qcomm/q01/q02/bb84",
        encode(m.QcommMessage(sender="q01", receiver="q02", channel="bb84", session="s", seq=0, stamp_ns=T, body={})),
        T,
    )
    rec.close()
    stats = rec.stats()
    with open(tmp_path / "many.mcap", "rb") as f:
        channels = make_reader(f).get_summary().channels
    assert len(channels) == stats["channels"] < 10 + 4 * qubots, sorted(c.topic for c in channels.values())


def test_an_existing_recording_is_never_overwritten(tmp_path: Path) -> None:
    path = tmp_path / "fleet.mcap"
    first = Recorder(str(path), "default", {})
    first.record_sample(KEY, encode(_state(0, T)), T)
    first.close()
    before = path.read_bytes()
    second = Recorder(str(path), "default", {})
    second.record_sample(KEY, encode(_state(1, T)), T + 1)
    assert second.stats()["path"] == str(tmp_path / "fleet.1.mcap")
    second.close()
    third = Recorder(str(path), "default", {})
    assert third.stats()["path"] == str(tmp_path / "fleet.2.mcap")
    third.close()
    assert path.read_bytes() == before
    forced = Recorder(str(path), "default", {}, overwrite=True)
    assert forced.stats()["path"] == str(path)
    forced.close()


def test_unwritable_path_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="cannot record to") as exc:
        Recorder(str(tmp_path), "default", {})  # a folder
    assert "\n" not in str(exc.value)


def test_a_stamp_of_2_to_the_64_leaves_the_file_readable_record_by_record(tmp_path: Path) -> None:
    path = tmp_path / "big.mcap"
    rec = Recorder(str(path), "default", {})
    for i in range(10):
        rec.record_sample(KEY, encode(_state(i, T + i)), T + i)
    huge = encode(_state(10, T)).replace(str(T).encode(), str(2**64).encode())
    rec.record_sample(KEY, huge, T + 10)
    rec.record_sample(KEY, encode(_state(11, T + 11)), T + 11)
    rec.close()
    with open(path, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        read = [msg for _s, _c, msg in reader.iter_messages()]
    with open(path, "rb") as f:
        streamed = [r for r in StreamReader(f).records if isinstance(r, McapMessage)]
    assert stats.message_count == len(read) == len(streamed)
    assert sum(1 for r in read if json.loads(r.data).get("stamp_ns") == 2**64) == 1


def test_split_by_size_and_duration_gives_numbered_standalone_files(tmp_path: Path) -> None:
    rec = Recorder(str(tmp_path / "d.mcap"), "default", {}, split_duration=1.0)
    for i in range(30):  # 3 s of log time
        rec.record_sample(KEY, encode(_state(i, T)), T + i * 100_000_000)
        if i % 10 == 9:
            rec._flush()  # the timer's step, run here so the test does not wait on it
    rec.close()
    assert [Path(p).name for p in rec.paths][:2] == ["d_000.mcap", "d_001.mcap"]
    seqs = []
    for p in rec.paths:
        info, msgs = _read(Path(p))
        assert "qubot-fleet" in info["meta"]
        seqs += [json.loads(msg.data)["seq"] for topic, _sc, msg in msgs if topic == KEY]
    assert seqs == list(range(30))  # nothing lost or repeated across the split


def test_flushed_within_a_second_without_close(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = Recorder(str(path), "default", {})
    t = time.time_ns()
    for i in range(30):
        rec.record_sample(KEY, encode(_state(i, t)), t + i)

    def flushed() -> list[int]:
        found = []
        with open(path, "rb") as f:
            try:
                for record in StreamReader(f, skip_magic=False).records:
                    if isinstance(record, McapMessage) and json.loads(record.data).get("id") == "q01":
                        found.append(record.sequence)
            except Exception:  # the file has no footer yet: reading stops at its end
                pass
        return found

    # the flusher runs every 0.5 s; one second is the promise (0.1 s for this thread's turn)
    wait_until(lambda: len(flushed()) == 30, 1.1, lambda: f"all 30 flushed (found {len(flushed())})")
    rec.close()


def test_many_threads_at_once(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    rec = Recorder(str(path), "default", {}, chunk_size=8192)
    t = time.time_ns()

    halfway = threading.Event()

    def work(q: int) -> None:
        key = f"qf/default/qubot/q{q:02d}/state"
        for i in range(200):
            if q == 0 and i == 100:
                halfway.set()
            s = m.QubotState(id=f"q{q:02d}", seq=i, stamp_ns=t, cell=(1, 1), status="idle")
            rec.record_sample(key, encode(s), time.time_ns())
            if i % 50 == 0:
                rec.record_liveliness(f"qf/default/qubot/q{q:02d}", "put", time.time_ns())

    threads = [threading.Thread(target=work, args=(q,)) for q in range(6)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    rec.close()
    _, msgs = _read(path)
    per_topic = Counter(topic for topic, _, _ in msgs)
    for q in range(6):
        assert per_topic[f"qf/default/qubot/q{q:02d}/state"] == 200
    assert per_topic["qf/default/liveliness"] == 24


def test_topics_and_exclude_choose_what_is_recorded(tmp_path: Path) -> None:
    path = tmp_path / "chosen.mcap"
    rec = Recorder(str(path), "default", {}, topics=["/qubot/"], exclude=["/sensor/"])
    _traffic(rec, 2, tasks=4)
    stats = rec.stats()
    rec.close()
    _, msgs = _read(path)
    topics = {topic for topic, _, _ in msgs}
    assert "qf/default/qubot/q01/state" in topics and "qf/default/task" not in topics
    assert not any("/sensor/" in topic for topic in topics) and stats["filtered"] > 0


def test_bad_arguments_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="fleet"):
        Recorder(str(tmp_path / "x.mcap"), "Bad/Fleet", {})
    with pytest.raises(ValueError, match="split size"):
        Recorder(str(tmp_path / "x.mcap"), "default", {}, split_size=10)
    with pytest.raises(ValueError, match="--topics"):
        Recorder(str(tmp_path / "x.mcap"), "default", {}, topics=["("])
    with pytest.raises(ValueError, match="liveliness kind"):
        with Recorder(str(tmp_path / "y.mcap"), "default", {}) as rec:
            rec.record_liveliness("qf/default/qubot/q01", "gone", 1)


def test_scenes_come_from_the_latest_state_and_validate(tmp_path: Path) -> None:
    world = load_world("rooms_with_corridor")
    path = tmp_path / "fox.mcap"
    rec = Recorder(str(path), "default", {}, world=world)
    for i in range(50):  # a burst of 50 moves at once: drawn from the latest, not 50 times
        rec.record_sample(KEY, encode(_state(i, T, (1, 1 + i % 8))), T + i * 1_000_000)
    rec.record_sample(
        "qf/default/qubot/q01/event",
        encode(m.TaskEvent(task_id="t-1", qubot="q01", attempt=1, event="failed", seq=0, stamp_ns=T, error="blocked")),
        T + 5,
    )
    survey = m.TaskEvent(
        task_id="t-2", qubot="q01", attempt=1, event="completed", seq=1, stamp_ns=T, result={"anomaly_cells": [[2, 3]]}
    )
    rec.record_sample("qf/default/qubot/q01/event", encode(survey), T + 6)
    rec._tick()  # the timer's step, here: the path so far is drawn with the next state
    rec.record_sample(KEY, encode(_state(50, T, (3, 3))), T + 60_000_000)
    rec._tick()
    rec.record_liveliness("qf/default/qubot/q01", "delete", T + 4_000_000_000)
    rec.close()
    _validate_all(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        updates = [json.loads(bytes(msg.data)) for _s, _c, msg in reader.iter_messages(topics=["/foxglove/scene"])]
        logs = [json.loads(bytes(msg.data)) for _s, _c, msg in reader.iter_messages(topics=["/foxglove/log"])]
    draws = [e for u in updates for e in u["entities"] if e["id"] == "qubot/q01"]
    assert 1 <= len(draws) <= 10
    assert any(e["id"] == "map" for u in updates for e in u["entities"])
    assert any("failed" in entry["message"] for entry in logs)
    paths = [e for u in updates for e in u["entities"] if e["id"] == "path/q01"]
    assert paths and len(paths[-1]["lines"][0]["points"]) >= 2  # the path so far
    anomalies = [e for u in updates for e in u["entities"] if e["id"].startswith("anomaly/q01/")]
    assert anomalies and anomalies[0]["cylinders"][0]["pose"]["position"]["x"] == 3.0
    assert any(d["id"] == "qubot/q01" for d in updates[-1]["deletions"])  # gone with its token


def test_record_command_refuses_bad_arguments_in_one_line(tmp_path: Path, capsys) -> None:
    from qubot_fleet.cli import main

    for argv, why in [
        (["record", "--fleet", "Bad/Fleet", "--out", str(tmp_path / "a.mcap")], "invalid fleet"),
        (["record", "--out", str(tmp_path)], "cannot record to"),  # a folder, not a file
        (["record", "--out", str(tmp_path / "b.mcap"), "--world", "atlantis"], "no map file"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and why in err, (argv, err)
