"""The Foxglove layout is generated for the fleet it shows; `replay serve` and `replay info`
as a new user meets them: a taken port is said (or skipped), an unfinished recording shows
its channels as written, never one per task."""

from __future__ import annotations

import json
import socket
import struct
from pathlib import Path

import pytest
from conftest import ROOT, run_cli
from mcap.reader import make_reader
from test_replay_cli import make_recording

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.nodes.recorder import Recorder
from qubot_fleet.ops import local_fleet
from qubot_fleet.ops.fleet_plan import qubot_ids
from qubot_fleet.recording.layout import CLICK_TOPIC, fleet_layout, recording_layout
from qubot_fleet.recording.reader import Recording
from qubot_fleet.world.grid import load_world

T = 1_700_000_000_000_000_000
WORLD = load_world("rooms_with_corridor")


def layout_topics(layout: dict) -> set[str]:
    panels = layout["configById"]
    topics = set(panels["3D!scene"]["topics"])
    topics.add(panels["Table!tasks"]["topicPath"].split(".", 1)[0])
    topics.add(panels["RosOut!log"]["topicToRender"])
    topics |= {p["value"].rsplit(".", 1)[0] for p in panels["Plot!sensor"]["paths"]}
    topics |= {p["value"].split(".", 1)[0] for p in panels["Plot!tasks"]["paths"]}
    return topics


def test_layout_names_its_fleet_every_qubot_and_a_fresh_request() -> None:
    layout = fleet_layout("lab", ["q02", "q01", "q03"], WORLD)
    plot = layout["configById"]["Plot!sensor"]["paths"]
    assert [p["value"] for p in plot] == [
        f"qf/lab/qubot/{q}/sensor/{s}.field_t" for q in ("q01", "q02", "q03") for s in ("squid", "hall")
    ]
    submit = json.loads(layout["configById"]["CallService!submit"]["requestPayload"])
    assert "request_id" not in submit and submit["params"]["goal"] == list(WORLD.goal)
    assert layout["configById"]["3D!scene"]["publish"] == {"type": "point", "pointTopic": CLICK_TOPIC}
    assert "publish" not in fleet_layout("lab", ["q01"], WORLD, goals=False)["configById"]["3D!scene"]


def test_shipped_layout_is_the_generators_output_for_a_default_launch() -> None:
    shipped = json.loads((ROOT / "deploy/foxglove/qubot-fleet.json").read_text())
    assert shipped == fleet_layout("default", qubot_ids(4), WORLD), (
        "stale: qubot-fleet deploy foxglove-layout -o deploy/foxglove/qubot-fleet.json --force"
    )


def test_every_topic_of_a_generated_layout_is_in_that_fleets_recording(tmp_path: Path) -> None:
    ids = ["q01", "q02"]
    rec = Recorder(str(tmp_path / "lab.mcap"), "lab", {}, world=WORLD)
    for i, q in enumerate(ids):
        for j, sensor in enumerate(("squid", "hall")):
            r = m.SensorReading(qubot=q, sensor=sensor, seq=j, stamp_ns=T, cell=(1, 1), value=1.0, unit="V",
                                field_t=1e-9, noise_t=1e-12)  # fmt: skip
            rec.record_sample(f"qf/lab/qubot/{q}/sensor/{sensor}", encode(r), T + i * 10 + j)
        state = m.QubotState(id=q, seq=0, stamp_ns=T, cell=(1, 1), status="idle")
        rec.record_sample(f"qf/lab/qubot/{q}/state", encode(state), T + i)
    task = m.TaskRecord(task_id="t1", request_id="r", kind="navigate", params={"goal": [1, 2]}, state="queued",
                        created_ns=T, updated_ns=T)  # fmt: skip
    rec.record_sample("qf/lab/task/t1", encode(task), T + 50)
    state = m.MainframeState(seq=0, stamp_ns=T, fleet="lab", tasks={"queued": 1}, qubots=ids)
    rec.record_sample("qf/lab/mainframe/state", encode(state), T + 60)
    rec.close()
    with open(tmp_path / "lab.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    missing = layout_topics(fleet_layout("lab", ids, WORLD)) - topics
    assert not missing, missing


def test_layout_files_from_the_cli(tmp_path: Path) -> None:
    out = tmp_path / "lab.json"
    done = run_cli("deploy", "foxglove-layout", "-o", str(out), "--fleet", "lab", "--ids", "q07,q09")
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text()) == fleet_layout("lab", ["q07", "q09"], WORLD)
    again = run_cli("deploy", "foxglove-layout", "-o", str(out), "--fleet", "other")
    assert again.returncode == 2 and "--force" in again.stderr and json.loads(out.read_text())["configById"]
    assert run_cli("deploy", "foxglove-layout", "-o", str(out), "--qubots", "2", "--force").returncode == 0

    src = tmp_path / "fleet.mcap"
    make_recording(src)
    with Recording(str(src)) as rec:
        layout = recording_layout(rec)
    assert layout == fleet_layout("default", ["q01", "q02"], WORLD, goals=False)  # a replay takes no clicks


def test_replay_serve_on_a_taken_port_says_so(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = tmp_path / "fleet.mcap"
    make_recording(src)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = run_cli("replay", "serve", str(src), "--foxglove", f"127.0.0.1:{port}")
        assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
        assert f"port {port} on 127.0.0.1 is taken" in out.stderr and "MCAP" not in out.stderr
        monkeypatch.setattr(local_fleet, "FOXGLOVE_PORT", port)
        (host, chosen), note = local_fleet.default_foxglove_address()
        assert host == "127.0.0.1" and chosen != port and note is not None and str(port) in note


def _cut_summary(src: Path, dst: Path) -> None:
    """The file as it was while being written: everything before its summary (no footer)."""
    data = src.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]  # footer: op, len, start, crc
    dst.write_bytes(data[:summary_start])


def test_an_unfinished_recording_lists_its_channels_not_one_per_task(tmp_path: Path) -> None:
    src = tmp_path / "fleet.mcap"
    make_recording(src)
    cut = tmp_path / "writing.mcap"
    _cut_summary(src, cut)
    done = run_cli("replay", "info", str(src), "--json")
    writing = run_cli("replay", "info", str(cut), "--json")
    assert done.returncode == writing.returncode == 0, writing.stderr
    finished, unfinished = json.loads(done.stdout), json.loads(writing.stdout)
    assert unfinished["state"] != "complete"
    assert [c["topic"] for c in unfinished["channels"]] == [c["topic"] for c in finished["channels"]]
    assert not any(c["topic"].startswith("qf/default/task/") for c in unfinished["channels"])
    assert {c["topic"]: c["count"] for c in unfinished["channels"]} == {
        c["topic"]: c["count"] for c in finished["channels"]
    }
    assert unfinished["tasks"] == finished["tasks"]
