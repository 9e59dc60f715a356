"""ROS 2 over rmw_zenoh: what `--ros2` puts on a real router, read as a ROS 2 process would.

A raw zenoh session (no code of ours on the reading side but the contract's JSON for the
ground truth) subscribes to domain 0's keys, decodes every sample with rosbags' CDR, reads
the attachments with zenoh-ext's deserializer and splits the liveliness tokens by hand, as
rmw_zenoh's `liveliness_utils.cpp` lays them out:
`@ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<ns>/<node>[/<topic>/<type>/<hash>/<qos>]`.
"""

from __future__ import annotations

import threading
from typing import Any

import pytest
from conftest import wait_until

rosbags_typesys = pytest.importorskip("rosbags.typesys")

from zenoh import ZBytes  # noqa: E402
from zenoh.ext import HistoryConfig, Int64, declare_advanced_subscriber, z_deserialize  # noqa: E402

from qubot_fleet.contract import messages as m  # noqa: E402
from qubot_fleet.contract.codec import decode  # noqa: E402
from qubot_fleet.contract.keys import Keys  # noqa: E402
from qubot_fleet.mesh import rpc  # noqa: E402
from qubot_fleet.world.grid import load_world  # noqa: E402

pytestmark = pytest.mark.slow

STORE = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
KEYS = Keys("default")
POSE, FIELD = "geometry_msgs/msg/PoseStamped", "sensor_msgs/msg/MagneticField"
DDS = {POSE: "geometry_msgs::msg::dds_::PoseStamped_", FIELD: "sensor_msgs::msg::dds_::MagneticField_"}
WORLD = load_world("rooms_with_corridor")
CELLS = [[4, 3], [4, 2], [4, 1], [4, 0], [3, 0], [2, 0]]


class Tap:
    """Samples of a key expression, kept raw (decoded later, off the zenoh thread)."""

    def __init__(self, session: Any, key: str) -> None:
        self.items: list[tuple[str, bytes, bytes | None]] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: Any) -> None:
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self._lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes(), att))

    def take(self) -> list[tuple[str, bytes, bytes | None]]:
        with self._lock:
            return list(self.items)


def split_token(key: str) -> dict[str, str]:
    parts = key.split("/")
    names = ["admin", "domain", "zid", "nid", "id", "kind", "enclave", "ns", "node"]
    if len(parts) == 13:
        names += ["topic", "type", "hash", "qos"]
    assert len(parts) == len(names), key
    return {n: p.replace("%", "/") if n in ("enclave", "ns", "topic") else p for n, p in zip(names, parts)}


def record(task_id: str, params: dict[str, Any]) -> m.TaskRecord:
    now = m.now_ns()
    return m.TaskRecord(
        task_id=task_id, request_id=f"r-{task_id}", kind="survey", params=params, state="queued", created_ns=now,
        updated_ns=now,
    )  # fmt: skip


def test_qubots_pose_and_field_decode_with_rosbags_and_tokens_parse(procs, router, session) -> None:
    ros = Tap(session, "0/**")
    states = Tap(session, KEYS.all_states)
    readings = Tap(session, f"{KEYS.base}/qubot/*/sensor/*")
    sensors = {"q01": "squid", "q02": "hall"}
    children = {
        qid: procs.start(  # alone on the map: no mainframe, so no traffic schedule
            "qubot",
            "--id",
            qid,
            "--traffic",
            "off",
            "--ros2",
            "--rate",
            "20",
            "--seed",
            "3",
            *router.mesh_args,
            name=qid,
        )
        for qid in sensors
    }
    for qid, child in children.items():
        child.wait_for(f"qubot {qid} ready", timeout=20)
    for qid, sensor in sensors.items():
        wait_until(lambda q=qid: rpc.query(session, KEYS.qubot_bid(q), m.Bid, record("p", {"cells": [[4, 4]]}), 0.5),
                   15, f"{qid} reachable")  # fmt: skip
        ack = rpc.call(session, KEYS.qubot_assign(qid), m.Ack,
                       m.Assignment(task=record(f"s-{qid}", {"cells": CELLS, "sensor": sensor}), attempt=1))  # fmt: skip
        assert ack.accepted, ack.reason

    def field_samples() -> bool:
        keys = {k for k, _, _ in ros.take()}
        return all(any(f"/qf/{q}/{s}/" in f"/{k}" for k in keys) for q, s in sensors.items())

    wait_until(field_samples, 30, "MagneticField samples of both qubots")
    got = ros.take()
    truth_cells = {q: set() for q in sensors}
    for _key, raw, _att in states.take():
        s = decode(raw, m.QubotState)
        truth_cells[s.id].add((s.cell[0], s.cell[1]))
    truth_fields = {}
    for _key, raw, _att in readings.take():
        r = decode(raw, m.SensorReading)
        truth_fields.setdefault((r.qubot, r.sensor), []).append((r.field_t, r.noise_t))

    def all_tokens() -> list[str]:  # both qubots' node and four publishers, once the router has them all
        got = [str(reply.ok.key_expr) for reply in session.liveliness().get("@ros2_lv/0/**", timeout=2) if reply.ok]
        return got if all(sum(f"/%qf/{q}/" in t + "/" for t in got) == 5 for q in sensors) else []

    tokens = wait_until(all_tokens, 10, "both qubots' liveliness tokens")
    parsed = [split_token(t) for t in tokens]
    by_node = {p["node"]: [x for x in parsed if x["node"] == p["node"]] for p in parsed}
    for qid, sensor in sensors.items():
        mine = by_node[qid]
        node = [p for p in mine if p["kind"] == "NN"]
        assert len(node) == 1 and node[0]["ns"] == "/qf" and node[0]["enclave"] == "/"
        assert len({p["zid"] for p in mine}) == 1, "one session: one zid on all its entities"
        pubs = {p["topic"]: p for p in mine if p["kind"] == "MP"}
        assert {f"/qf/{qid}/pose", f"/qf/{qid}/squid", f"/qf/{qid}/hall", "/diagnostics"} <= set(pubs)
        assert len({p["id"] for p in mine}) == len(mine), "entity ids are unique within the node"
        for topic, type_name in ((f"/qf/{qid}/pose", POSE), (f"/qf/{qid}/{sensor}", FIELD)):
            pub = pubs[topic]
            assert pub["type"] == DDS[type_name] and pub["hash"] == STORE.hash_rihs01(type_name)
            assert pub["qos"].split(":")[1] == "", "volatile (the default) durability"
            key = f"0{topic}/{DDS[type_name]}/{pub['hash']}"
            samples = [(raw, att) for k, raw, att in got if k == key]
            assert samples, f"no samples on {key}"
            seqs, gids = [], set()
            for raw, att in samples:
                assert raw[:4] == b"\x00\x01\x00\x00", "CDR little-endian encapsulation"
                msg = STORE.deserialize_cdr(raw, type_name)
                seq, stamp, gid = z_deserialize(tuple[Int64, Int64, bytes], ZBytes(att))
                seqs.append(seq)
                gids.add(gid)
                assert len(gid) == 16 and stamp > 1_600_000_000 * 10**9
                assert msg.header.frame_id == "map"
                if type_name == POSE:
                    cell = (round(-msg.pose.position.y), round(msg.pose.position.x))
                    assert cell in truth_cells[qid], (cell, truth_cells[qid])
                    assert msg.pose.orientation.w == 1.0
                else:
                    truth = truth_fields[(qid, sensor)]
                    assert any(
                        abs(msg.magnetic_field.z + f) <= 1e-15 + 1e-9 * abs(f)
                        and abs(msg.magnetic_field_covariance[8] - n * n) <= 1e-9 * n * n
                        for f, n in truth
                    ), "field z and its variance come from one of the qubot's readings"
                    assert msg.magnetic_field.x == msg.magnetic_field.y == 0.0
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "sequence numbers count up without gaps"
            assert len(gids) == 1
    keys_of_gid: dict[bytes, set[str]] = {}
    for key, _raw, att in got:
        keys_of_gid.setdefault(z_deserialize(tuple[Int64, Int64, bytes], ZBytes(att))[2], set()).add(key)
    assert all(len(keys) == 1 for keys in keys_of_gid.values()), "a GID names one publisher, on one key"
    shared = [g for g, keys in keys_of_gid.items() if any(k.startswith("0/diagnostics/") for k in keys)]
    assert len(shared) == 2, "both qubots publish on the one /diagnostics topic, each with its own GID"


def test_mainframe_map_is_latched_and_fleet_markers_follow(procs, router, session) -> None:
    mainframe = procs.start("mainframe", "--db", ":memory:", "--map", "rooms_with_corridor", "--ros2",
                            *router.mesh_args, name="mainframe")  # fmt: skip
    mainframe.wait_for("mainframe ready", timeout=20)
    humble_pose = Tap(session, "0/qf/q07/pose/**")
    # q07 speaks to Humble's rmw_zenoh, which has no type hashes: its keys say so
    procs.start(
        "qubot", "--id", "q07", "--ros2", "--ros2-distro", "humble", "--rate", "5", *router.mesh_args, name="q07"
    ).wait_for("qubot q07 ready", timeout=20)
    grid_hash = STORE.hash_rihs01("nav_msgs/msg/OccupancyGrid")
    map_key = f"0/qf/map/nav_msgs::msg::dds_::OccupancyGrid_/{grid_hash}"
    late: list[bytes] = []
    # a subscriber that joins after the map was put still gets it: TRANSIENT_LOCAL
    sub = declare_advanced_subscriber(
        session,
        map_key,
        lambda s: late.append(s.payload.to_bytes()),
        history=HistoryConfig(detect_late_publishers=True),
    )
    try:
        wait_until(lambda: late, 10, "the latched map")
    finally:
        sub.undeclare()
    grid = STORE.deserialize_cdr(late[0], "nav_msgs/msg/OccupancyGrid")
    assert (grid.info.width, grid.info.height) == (WORLD.cols, WORLD.rows)
    for r in range(WORLD.rows):
        for c in range(WORLD.cols):
            assert grid.data[(WORLD.rows - 1 - r) * WORLD.cols + c] == (100 if WORLD.blocked[r, c] else 0)

    def tokens() -> list[dict[str, str]]:
        return [split_token(str(x.ok.key_expr)) for x in session.liveliness().get("@ros2_lv/0/**", timeout=2) if x.ok]

    def both() -> list[dict[str, str]]:  # the map's and q07's pose tokens, once the router has both
        got = tokens()
        return got if {"/qf/map", "/qf/q07/pose"} <= {t.get("topic") for t in got} else []

    token = wait_until(both, 10, "the map's and q07's publisher tokens")
    latched = [t for t in token if t.get("topic") == "/qf/map"]
    assert latched[0]["qos"].split(":")[1] == "1", "durability TRANSIENT_LOCAL in the token"
    markers = Tap(
        session,
        f"0/qf/fleet/visualization_msgs::msg::dds_::MarkerArray_/{STORE.hash_rihs01('visualization_msgs/msg/MarkerArray')}",
    )

    def q07_marker() -> Any:
        for _k, raw, _a in markers.take():
            arr = STORE.deserialize_cdr(raw, "visualization_msgs/msg/MarkerArray")
            labels = [mk.text for mk in arr.markers if mk.ns == "labels"]
            if "q07" in labels:
                return arr
        return None

    wait_until(q07_marker, 10, "a marker for q07")
    key, raw, _att = wait_until(humble_pose.take, 10, "q07's pose")[0]
    assert key == "0/qf/q07/pose/geometry_msgs::msg::dds_::PoseStamped_/TypeHashNotSupported"
    assert STORE.deserialize_cdr(raw, POSE).header.frame_id == "map"
    q07 = [t for t in token if t.get("topic") == "/qf/q07/pose"]
    assert q07[0]["hash"] == "TypeHashNotSupported"
