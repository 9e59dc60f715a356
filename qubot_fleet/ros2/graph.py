"""rmw_zenoh's layout of a ROS 2 graph on zenoh: data keys, liveliness tokens, QoS, GIDs.

Why spelt here once: a ROS 2 process using `rmw_zenoh_cpp` finds a topic only through
the liveliness token of a publisher on it, and reads a sample only from the key built
the same way, so every character must match rmw_zenoh's own code
(`liveliness_utils.cpp`, `TopicInfo`, `Entity`):

- data key: `<domain>/<topic without its leading slash>/<type>/<type hash>`, the type in
  its DDS spelling (`geometry_msgs::msg::dds_::PoseStamped_`), the hash `RIHS01_<hex>`;
- token: `@ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP|MS|SS|SC>/<enclave>/<namespace>/<node>`
  and, for a publisher, `/<topic>/<type>/<hash>/<qos>`, every `/` inside a name
  written `%` (an empty namespace is `%`);
- QoS: `reliability:durability:history,depth:deadline_s,ns:lifespan_s,ns:liveliness,s,ns`
  with each value left empty where it is ROS 2's default (reliable, volatile,
  keep-last 10, infinite times, automatic liveliness).

A GID is 16 bytes naming a publisher in every sample's attachment; rmw_zenoh hashes its
token with XXH3-128, this side with BLAKE2b-128 (a GID is opaque to its readers: only
uniqueness and stability matter).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

__all__ = [
    "ADMIN_SPACE",
    "DEFAULT_QOS",
    "DISTROS",
    "LATCHED_QOS",
    "NO_TYPE_HASH",
    "Entity",
    "Ros2Options",
    "TokenError",
    "Topic",
    "data_key",
    "dds_type",
    "gid",
    "namespace",
    "parse_data_key",
    "parse_qos",
    "parse_token",
    "ros_type",
]

ADMIN_SPACE = "@ros2_lv"
DISTROS = ("jazzy", "humble")  # ROS 2 releases rmw_zenoh ships for; Humble has no type hashes
NO_TYPE_HASH = "TypeHashNotSupported"  # what Humble's rmw_zenoh puts where Jazzy puts RIHS01_...
ENTITY_KINDS = {"NN": "node", "MP": "publisher", "MS": "subscription", "SS": "service", "SC": "client"}
# Durability 1 is RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL; every other value is the default.
DEFAULT_QOS = "::,:,:,:,,"
LATCHED_QOS = ":1:,:,:,:,,"
_DURABILITY = {"": "volatile", "1": "transient_local", "2": "volatile", "0": "system_default", "3": "unknown"}
_RELIABILITY = {"": "reliable", "1": "reliable", "2": "best_effort", "0": "system_default", "3": "unknown"}
_TYPE = re.compile(r"^(?P<pkg>\w+)/(?P<sub>msg|srv)/(?P<name>\w+)$")
_DDS_TYPE = re.compile(r"^(?P<pkg>\w+)::(?P<sub>msg|srv)::dds_::(?P<name>\w+)_$")


class TokenError(ValueError):
    """A liveliness token that is not rmw_zenoh's."""


def namespace(fleet: str) -> str:
    """The ROS namespace of a fleet's nodes: `/qf` for the default fleet, `/qf/<fleet>` otherwise."""
    return "/qf" if fleet == "default" else f"/qf/{fleet}"


def dds_type(ros: str) -> str:
    """`geometry_msgs/msg/PoseStamped` -> `geometry_msgs::msg::dds_::PoseStamped_` (rmw_zenoh's keys)."""
    match = _TYPE.match(ros)
    if match is None:
        raise ValueError(f"not a ROS 2 type name: {ros!r}")
    return f"{match['pkg']}::{match['sub']}::dds_::{match['name']}_"


def ros_type(dds: str) -> str:
    """The inverse of `dds_type`; a name already in ROS spelling is returned as it is."""
    match = _DDS_TYPE.match(dds)
    if match is None:
        if _TYPE.match(dds):
            return dds
        raise ValueError(f"not a DDS type name: {dds!r}")
    return f"{match['pkg']}/{match['sub']}/{match['name']}"


def data_key(domain: int, topic: str, type_name: str, type_hash: str) -> str:
    return f"{domain}/{topic.strip('/')}/{dds_type(type_name)}/{type_hash}"


def parse_data_key(key: str) -> Topic | None:
    """A data key read back into its topic (domain dropped), or None when it is not one."""
    parts = key.split("/")
    if len(parts) < 4 or not parts[0].isdigit() or not (parts[-1].startswith("RIHS01_") or parts[-1] == NO_TYPE_HASH):
        return None
    try:
        type_name = ros_type(parts[-2])
    except ValueError:
        return None
    return Topic("/" + "/".join(parts[1:-2]), type_name, parts[-1])


def _mangle(name: str) -> str:
    return name.replace("/", "%")


def _demangle(part: str) -> str:
    return part.replace("%", "/")


def gid(token: str) -> bytes:
    return hashlib.blake2b(token.encode(), digest_size=16).digest()


@dataclass(frozen=True)
class Ros2Options:
    """Where and as what the fleet appears to ROS 2: its domain and the distribution whose
    rmw_zenoh reads it (the message definitions are the same; the keys' type hash is not)."""

    domain: int = 0
    distro: str = "jazzy"

    def __post_init__(self) -> None:
        if self.distro not in DISTROS:
            raise ValueError(f"unknown ROS 2 distribution {self.distro!r} (known: {', '.join(DISTROS)})")


@dataclass(frozen=True)
class Topic:
    name: str  # fully qualified, e.g. /qf/q01/pose
    type_name: str  # ROS spelling, e.g. geometry_msgs/msg/PoseStamped
    type_hash: str  # RIHS01_<64 hex>
    qos: str = DEFAULT_QOS

    @property
    def latched(self) -> bool:
        return parse_qos(self.qos)["durability"] == "transient_local"


@dataclass(frozen=True)
class Entity:
    """One entity of the graph: a node (`topic` None) or one of its endpoints."""

    domain: int
    zid: str
    nid: int
    id: int
    kind: str  # NN, MP, MS, SS, SC
    namespace: str
    node: str
    topic: Topic | None = None
    enclave: str = "/"

    def token(self) -> str:
        parts = [
            ADMIN_SPACE,
            str(self.domain),
            self.zid,
            str(self.nid),
            str(self.id),
            self.kind,
            _mangle(self.enclave),
            _mangle(self.namespace),
            _mangle(self.node),
        ]
        if self.topic is not None:
            t = self.topic
            parts += [_mangle(t.name), _mangle(dds_type(t.type_name)), t.type_hash, t.qos]
        return "/".join(parts)

    @property
    def node_name(self) -> str:
        """The node's fully qualified name (`/qf/q01`)."""
        return f"{self.namespace.rstrip('/')}/{self.node}"


def parse_qos(text: str) -> dict[str, str]:
    parts = text.split(":")
    if len(parts) != 6 or len(parts[2].split(",")) != 2 or len(parts[5].split(",")) != 3:
        raise TokenError(f"not an rmw_zenoh QoS string: {text!r}")
    history, depth = parts[2].split(",")
    return {
        "reliability": _RELIABILITY.get(parts[0], parts[0]),
        "durability": _DURABILITY.get(parts[1], parts[1]),
        "history": {"": "keep_last", "1": "keep_last", "2": "keep_all"}.get(history, history),
        "depth": depth or "10",
    }


def parse_token(key: str) -> Entity:
    """A liveliness token read back into its entity; TokenError when it is not one."""
    parts = key.split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE:
        raise TokenError(f"not an rmw_zenoh liveliness token: {key!r}")
    if any(not p for p in parts):
        raise TokenError(f"a liveliness token with an empty part: {key!r}")
    kind = parts[5]
    if kind not in ENTITY_KINDS:
        raise TokenError(f"unknown entity kind {kind!r} in {key!r}")
    try:
        domain, nid, eid = int(parts[1]), int(parts[3]), int(parts[4])
    except ValueError:
        raise TokenError(f"non-numeric domain or ids in {key!r}") from None
    topic = None
    if kind != "NN":
        if len(parts) != 13:
            raise TokenError(f"an endpoint token needs 13 parts, got {len(parts)}: {key!r}")
        parse_qos(parts[12])
        topic = Topic(_demangle(parts[9]), ros_type(_demangle(parts[10])), parts[11], parts[12])
    elif len(parts) != 9:
        raise TokenError(f"a node token has 9 parts, got {len(parts)}: {key!r}")
    return Entity(
        domain, parts[2], nid, eid, kind, _demangle(parts[7]), _demangle(parts[8]), topic, _demangle(parts[6])
    )
