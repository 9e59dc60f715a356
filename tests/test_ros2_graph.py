"""rmw_zenoh's graph spelt by ros2.graph, and its attachment by mesh.attachment: tokens
and keys read back into what wrote them, foreign ones refused with a reason."""

from __future__ import annotations

import pytest
from zenoh.ext import Int64, z_serialize

from qubot_fleet.mesh import attachment
from qubot_fleet.ros2.graph import (
    DEFAULT_QOS,
    LATCHED_QOS,
    Entity,
    Ros2Options,
    TokenError,
    Topic,
    data_key,
    dds_type,
    parse_data_key,
    parse_qos,
    parse_token,
    ros_type,
)

POSE = Topic("/qf/q01/pose", "geometry_msgs/msg/PoseStamped", "RIHS01_" + "ab" * 32)


def test_tokens_read_back_and_name_their_parts() -> None:
    node = Entity(3, "4f2a", 0, 0, "NN", "/qf", "q01")
    assert node.token() == "@ros2_lv/3/4f2a/0/0/NN/%/%qf/q01"
    pub = Entity(3, "4f2a", 0, 2, "MP", "/qf", "q01", POSE)
    token = pub.token()
    assert token == (
        "@ros2_lv/3/4f2a/0/2/MP/%/%qf/q01/%qf%q01%pose/geometry_msgs::msg::dds_::PoseStamped_/"
        f"{POSE.type_hash}/::,:,:,:,,"
    )
    assert parse_token(token) == pub and parse_token(node.token()) == node
    assert parse_token(token).node_name == "/qf/q01"


@pytest.mark.parametrize(
    "bad",
    [
        "@ros2_lv/0/z/0/0/XX/%/%/n",  # unknown entity kind
        "@ros2_lv/0/z/0/0/NN/%/%",  # too short
        "@ros2_lv/x/z/0/0/NN/%/%/n",  # domain not a number
        "@ros2_lv/0/z/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/RIHS01_00",  # no QoS
        "@ros2_lv/0/z/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/RIHS01_00/bad",  # QoS not rmw_zenoh's
        "qf/default/qubot/q01",
    ],
)
def test_foreign_tokens_are_refused(bad: str) -> None:
    with pytest.raises(TokenError):
        parse_token(bad)


def test_qos_strings_and_keys() -> None:
    assert parse_qos(DEFAULT_QOS) == {"reliability": "reliable", "durability": "volatile", "history": "keep_last",
                                      "depth": "10"}  # fmt: skip
    assert parse_qos(LATCHED_QOS)["durability"] == "transient_local"
    assert Topic("/m", "nav_msgs/msg/OccupancyGrid", "RIHS01_00", LATCHED_QOS).latched and not POSE.latched
    key = data_key(0, POSE.name, POSE.type_name, POSE.type_hash)
    assert key == f"0/qf/q01/pose/geometry_msgs::msg::dds_::PoseStamped_/{POSE.type_hash}"
    assert parse_data_key(key) == POSE
    humble = parse_data_key("0/chatter/std_msgs::msg::dds_::String_/TypeHashNotSupported")
    assert humble is not None and humble.type_name == "std_msgs/msg/String"
    assert parse_data_key("qf/default/qubot/q01/state") is None
    assert ros_type(dds_type("sensor_msgs/msg/MagneticField")) == "sensor_msgs/msg/MagneticField"
    with pytest.raises(ValueError):
        dds_type("PoseStamped")
    with pytest.raises(ValueError):
        Ros2Options(0, "rolling")


def test_attachment_round_trip_and_both_layouts() -> None:
    gid = bytes(range(16))
    raw = attachment.encode(41, 1_700_000_000_000_000_000, gid)
    # int64 LE, int64 LE, then the GID as a length-prefixed sequence (LEB128 16)
    assert raw[:8] == (41).to_bytes(8, "little") and raw[16] == 16 and raw[17:] == gid
    assert attachment.decode(raw) == attachment.Attachment(41, 1_700_000_000_000_000_000, gid)
    named = z_serialize(("sequence_number", Int64(7), "source_timestamp", Int64(9), "source_gid", gid)).to_bytes()
    assert attachment.decode(named) == attachment.Attachment(7, 9, gid)
    for bad in (b"", b"\x01\x02", attachment.encode(1, 2, gid)[:-3]):
        with pytest.raises(attachment.AttachmentError):
            attachment.decode(bad)
    with pytest.raises(ValueError):
        attachment.encode(1, 2, b"short")
