"""`replay export --format rosbag2`: the bag reads back in rosbags, message for message,
and every message decodes with mcap-ros2-support (the decoder Foxglove's tools use)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from conftest import run_cli
from test_replay_cli import FLEET, make_recording

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import decode
from qubot_fleet.recording.reader import Recording

rosbag2 = pytest.importorskip("rosbags.rosbag2")
typesys = pytest.importorskip("rosbags.typesys")
mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")

STORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def _source(path: Path) -> tuple[dict[str, list[m.QubotState]], list[m.SensorReading]]:
    states: dict[str, list[m.QubotState]] = {}
    readings: list[m.SensorReading] = []
    with Recording(str(path)) as rec:
        for item in rec.messages():
            if item.channel.role == "sample" and item.channel.type_name == "QubotState":
                s = decode(item.data, m.QubotState)
                states.setdefault(s.id, []).append(s)
            elif item.channel.role == "sample" and item.channel.type_name == "SensorReading":
                readings.append(decode(item.data, m.SensorReading))
    return states, readings


def test_rosbag2_export_reads_back_in_rosbags_and_mcap_ros2(tmp_path: Path) -> None:
    src = tmp_path / "fleet.mcap"
    make_recording(src)
    states, readings = _source(src)
    assert FLEET == "default" and set(states) == {"q01", "q02"} and readings
    bag = tmp_path / "bag"
    out = run_cli("replay", "export", str(src), str(bag), "--format", "rosbag2")
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]

    seen: dict[str, list] = {}
    with rosbag2.Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, ns, raw in reader.messages():
            seen.setdefault(conn.topic, []).append((ns, STORE.deserialize_cdr(raw, conn.msgtype)))
        assert reader.message_count == sum(len(v) for v in seen.values())
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert types["/qf/q01/pose"] == "geometry_msgs/msg/PoseStamped"
    assert types["/qf/q02/squid"] == "sensor_msgs/msg/MagneticField"
    assert types["/qf/map"] == "nav_msgs/msg/OccupancyGrid" and types["/diagnostics"].startswith("diagnostic_msgs/")
    assert qos["/qf/map"][0].durability.name == "TRANSIENT_LOCAL", "the map is latched"
    for qid, truth in states.items():
        poses = [msg for _ns, msg in seen[f"/qf/{qid}/pose"]]
        assert len(poses) == len(truth), "one PoseStamped per recorded state"
        for pose, state in zip(poses, truth):
            assert (round(-pose.pose.position.y), round(pose.pose.position.x)) == tuple(state.cell)
            assert pose.header.stamp.sec * 10**9 + pose.header.stamp.nanosec == state.stamp_ns
    fields = [msg for _ns, msg in seen["/qf/q02/squid"]]
    assert len(fields) == len(readings)
    for msg, reading in zip(fields, readings):
        assert msg.magnetic_field.z == -reading.field_t and msg.magnetic_field_covariance[8] == reading.noise_t**2
    grid = seen["/qf/map"][0][1]
    assert grid.info.width == 13 and grid.info.height == 13 and 100 in set(grid.data.tolist())
    diag_names = Counter(msg.status[0].hardware_id for _ns, msg in seen["/diagnostics"])
    assert set(diag_names) == {"q01", "q02"} and all(2 <= n <= 4 for n in diag_names.values()), "about 1 Hz over 3 s"

    from mcap.reader import make_reader

    decoded = 0
    with open(bag / "bag.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        for schema, channel, _message, ros_msg in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert ros_msg is not None
            decoded += 1
    assert decoded == sum(len(v) for v in seen.values())


def test_rosbag2_export_never_writes_into_an_existing_folder(tmp_path: Path) -> None:
    src = tmp_path / "fleet.mcap"
    make_recording(src)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    out = run_cli("replay", "export", str(src), str(tmp_path / "mine"), "--format", "rosbag2")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "exists" in out.stderr
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]
