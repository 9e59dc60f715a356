"""`replay recover`: cut files, a killed recorder, and a reader of another make checking ours."""

from __future__ import annotations

import json
import signal
from collections import Counter
from pathlib import Path

import small_mcap
from mcap.reader import make_reader
from recorder_harness import FLEET, expected_topics, pub_counts, start_pub, wait_flushed

from qubot_fleet.cli import main
from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.nodes.recorder import Recorder
from qubot_fleet.recording.channels import route

KEY = "qf/default/qubot/q01/state"
T0 = 1_800_000_000_000_000_000


def _counts_mcap(path: Path) -> Counter[str]:
    with open(path, "rb") as f:
        return Counter(ch.topic for _s, ch, _m in make_reader(f).iter_messages())


def _counts_small(path: Path) -> Counter[str]:
    with open(path, "rb") as f:
        return Counter(ch.topic for _s, ch, _m in small_mcap.read_message(f))


def test_cut_mid_chunk_recovers_every_flushed_message(tmp_path: Path, capsys) -> None:
    full = tmp_path / "full.mcap"
    rec = Recorder(str(full), "default", {}, chunk_size=4096)
    for i in range(400):
        rec.record_sample(
            KEY, encode(m.QubotState(id="q01", seq=i, stamp_ns=T0 + i, cell=(1, 1), status="idle")), T0 + i * 1000
        )
    rec.close()
    data = full.read_bytes()
    with open(full, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 5
    chunk_of = _chunk_of_each_state(full)
    for k in (2, len(chunks) // 2, len(chunks) - 1):
        victim = chunks[k]
        cut = tmp_path / f"cut-{victim.chunk_start_offset}.mcap"
        cut.write_bytes(data[: victim.chunk_start_offset + victim.chunk_length // 2])  # mid-chunk
        # every message in the chunks before the cut had been flushed: all of those come back
        expect = sum(1 for chunk in chunk_of.values() if chunk < k)
        out = tmp_path / f"fixed-{victim.chunk_start_offset}.mcap"
        code = main(["replay", "recover", str(cut), str(out)])
        report = capsys.readouterr().out
        assert code == 1 and "LOST DATA" in report  # the cut chunk is gone, and it says so
        with open(out, "rb") as f:
            reader = make_reader(f)
            assert reader.get_summary() is not None  # a valid, finished file
            seqs = [json.loads(bytes(msg.data))["seq"] for _s, ch, msg in reader.iter_messages() if ch.topic == KEY]
        assert seqs == list(range(len(seqs))) and len(seqs) >= expect  # a gapless prefix, none missing
        assert f"recovered {sum(_counts_mcap(out).values())} messages" in report
        assert _counts_small(out) == _counts_mcap(out)

    code = main(["replay", "recover", str(full), str(tmp_path / "same.mcap")])
    assert code == 0 and "nothing lost" in capsys.readouterr().out
    assert _counts_mcap(tmp_path / "same.mcap") == _counts_mcap(full)


def test_killed_recorder_loses_nothing_older_than_a_second(procs, router, tmp_path: Path, capsys) -> None:
    out = tmp_path / "killed.mcap"
    rec = procs.start("record", "--fleet", FLEET, "--out", str(out), *router.mesh_args, name="record")
    rec.wait_for("recorder ready")
    pub = start_pub(procs, router, n_qubots=2, n_states=20, rate=40.0)
    sent = pub_counts(pub)
    # The recorder flushes at least once a second: 2 s after the last message (1 s of margin
    # for the router's delivery on a loaded machine) all of it is in the file, unfinished.
    wait_flushed(out, expected_topics(sent, n_qubots=2), timeout=2.0)
    rec.signal(signal.SIGKILL)
    rec.proc.wait(10)
    assert "recorder finished" not in rec.output()
    with open(out, "rb") as f:
        assert f.read()[-8:] != b"\x89MCAP0\r\n"  # really unfinished: no footer

    code = main(["replay", "info", str(out)])
    assert code == 0 and "unfinished" in capsys.readouterr().out
    fixed = tmp_path / "fixed.mcap"
    code = main(["replay", "recover", str(out), str(fixed)])
    report = capsys.readouterr().out
    assert code == 0 and "nothing lost" in report, report
    got = _counts_mcap(fixed)
    families: Counter[str] = Counter()
    for key, n in sent.items():  # channels per key family: task records share one
        families[route(FLEET, key).topic] += n
    for key, n in families.items():
        assert got[key] >= n - (1 if key == f"qf/{FLEET}/qubot/q01/state" else 0), key  # one raw went beside it
    assert got[f"qf/{FLEET}/undecodable"] == 1
    with open(fixed, "rb") as f:
        seqs = [
            json.loads(msg.data)["seq"]
            for _s, ch, msg in make_reader(f).iter_messages()
            if ch.topic == f"qf/{FLEET}/qubot/q02/state"
        ]
    assert seqs == list(range(20))
    assert _counts_small(fixed) == got


def test_a_file_that_grows_while_it_is_scanned_is_read_to_the_size_it_had(tmp_path: Path) -> None:
    from qubot_fleet.recording.scan import Scanner

    full = tmp_path / "growing.mcap"
    rec = Recorder(str(full), "default", {}, chunk_size=4096)
    for i in range(300):
        rec.record_sample(
            KEY, encode(m.QubotState(id="q01", seq=i, stamp_ns=T0 + i, cell=(1, 1), status="idle")), T0 + i * 1000
        )
    rec.close()
    with open(full, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    # measured when the writer had put only 4 bytes down of the record header of the chunk
    # after the first one that holds messages (the writer may put schemas and channels in
    # a chunk of their own first)
    first = next(i for i, c in enumerate(chunks) if c.message_index_offsets)
    size = chunks[first + 1].chunk_start_offset + 4
    with open(full, "rb") as f:
        scanner = Scanner(f, size, chunk_marks=True)
        seqs = [r.sequence for r in scanner.records() if getattr(r, "channel_id", None) is not None]
    assert scanner.end.state == "truncated" and scanner.end.lost_bytes == 4
    assert seqs and seqs == list(range(1, len(seqs) + 1))  # that chunk, whole (the SDK counts from 1)


def _chunk_of_each_state(path: Path) -> dict[int, int]:
    from mcap.records import Message as McapMessage

    from qubot_fleet.recording.scan import ChunkStart, Scanner

    out, k, channel = {}, -1, None
    with open(path, "rb") as f:
        for record in Scanner(f, path.stat().st_size, chunk_marks=True).records():
            if isinstance(record, ChunkStart):
                k += 1
            elif getattr(record, "topic", None) == KEY:
                channel = record.id
            elif isinstance(record, McapMessage) and record.channel_id == channel:
                out[record.sequence] = k
    return out


def test_damaged_chunk_in_the_middle_is_skipped_and_reported(tmp_path: Path, capsys) -> None:
    full = tmp_path / "full.mcap"
    rec = Recorder(str(full), "default", {}, chunk_size=4096)
    for i in range(300):
        rec.record_sample(
            KEY, encode(m.QubotState(id="q01", seq=i, stamp_ns=T0 + i, cell=(1, 1), status="idle")), T0 + i * 1000
        )
    rec.close()
    with open(full, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    victim, after = chunks[2], chunks[3]
    data = bytearray(full.read_bytes())
    mid = victim.chunk_start_offset + victim.chunk_length - 20
    data[mid : mid + 8] = b"\xde\xad\xbe\xef" * 2  # inside its compressed records
    # no footer either: the scanner must read it
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data[: after.chunk_start_offset + after.chunk_length]))
    fixed = tmp_path / "fixed.mcap"
    code = main(["replay", "recover", str(broken), str(fixed)])
    report = capsys.readouterr().out
    assert code == 1 and "1 damaged chunk(s) skipped" in report
    with open(fixed, "rb") as f:
        seqs = [msg.sequence for _s, ch, msg in make_reader(f).iter_messages() if ch.topic == KEY]
    chunk_of = _chunk_of_each_state(full)  # which chunk (in file order) held each seq
    lost = {seq for seq, k in chunk_of.items() if k == 2}
    kept = {seq for seq, k in chunk_of.items() if k in (0, 1, 3)}
    assert lost and set(seqs) == kept
    assert main(["replay", "recover", str(broken), str(tmp_path)]) == 2  # a folder is no output
    assert "is a directory" in capsys.readouterr().err
