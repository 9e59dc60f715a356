"""The fleet as standard ROS 2 messages, serialised as CDR by `rosbags` (never by hand).

Why these types: they are what RViz, Foxglove and `ros2 topic echo` show without a
plugin. A qubot's cell is a `geometry_msgs/msg/PoseStamped` in frame `map` (x = col,
y = -row, z = 0: the layout `recording.foxglove` draws, one metre a cell), every SQUID
and Hall reading a `sensor_msgs/msg/MagneticField` (the sensors read one component, along
their axis, which points down into the ground: map z is up, so the reading is
`magnetic_field.z = -field_t`, its variance `noise_t**2` in the covariance's z entry; x and
y are not measured and are 0 with variance 0, ROS's "unknown"), its status a
`diagnostic_msgs/msg/DiagnosticArray` on the shared `/diagnostics` topic; the mainframe's
map a latched `nav_msgs/msg/OccupancyGrid`, its fleet a `visualization_msgs/msg/MarkerArray`.

Types and hashes are ROS 2 Jazzy's as rosbags ships them (`Stores.ROS2_JAZZY`); these
five types have the same definitions in Humble, whose rmw_zenoh differs only in putting
`TypeHashNotSupported` where the hash goes (`type_hash(..., "humble")`). rosbags is the
`ros2` extra, imported only when a ROS 2 view is asked for.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from qubot_fleet.ros2.graph import DEFAULT_QOS, LATCHED_QOS, NO_TYPE_HASH, Topic, namespace

__all__ = [
    "DIAGNOSTICS",
    "DIAGNOSTICS_PERIOD_NS",
    "FRAME",
    "MAGNETIC_FIELD",
    "MARKERS_PERIOD_NS",
    "MARKER_ARRAY",
    "OCCUPANCY_GRID",
    "POSE_STAMPED",
    "FleetTopics",
    "QubotTopics",
    "ReadingLike",
    "StateLike",
    "decode",
    "diagnostics",
    "encode",
    "fleet_markers",
    "magnetic_field",
    "missing",
    "msgdef",
    "occupancy_grid",
    "pose_stamped",
    "qubot_topics",
    "to_dict",
    "type_hash",
]

FRAME = "map"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
MAGNETIC_FIELD = "sensor_msgs/msg/MagneticField"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
SENSORS = ("squid", "hall")
DIAGNOSTICS_PERIOD_NS = 1_000_000_000  # /diagnostics at 1 Hz per qubot, the ROS convention
MARKERS_PERIOD_NS = 500_000_000  # the fleet's markers twice a second
_STATUS_RGBA = {"idle": (0.2, 0.75, 0.3, 1.0), "busy": (1.0, 0.55, 0.1, 1.0), "offline": (0.5, 0.5, 0.5, 0.6)}


class StateLike(Protocol):
    """What the builders read of a state: a QubotState, or the node's own lighter view of
    the tick (a pydantic model costs more to build than the ROS message it becomes)."""

    @property
    def id(self) -> str: ...
    @property
    def seq(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def cell(self) -> Sequence[int]: ...
    @property
    def status(self) -> str: ...
    @property
    def task_id(self) -> str | None: ...
    @property
    def goal(self) -> Sequence[int] | None: ...
    @property
    def world(self) -> str | None: ...
    @property
    def rejected(self) -> Mapping[str, int]: ...
    @property
    def decisions(self) -> Mapping[str, int]: ...


class ReadingLike(Protocol):
    @property
    def stamp_ns(self) -> int: ...
    @property
    def field_t(self) -> float: ...
    @property
    def noise_t(self) -> float: ...


def missing() -> str | None:
    """Why the ROS 2 view cannot run here (one sentence), or None when it can."""
    try:
        import rosbags.typesys  # noqa: F401
    except ImportError:
        return "the ROS 2 view needs rosbags: pip install 'qubot-fleet[ros2]'"
    return None


@functools.cache
def _store() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _t(name: str) -> Any:
    return _store().types[name]


@functools.cache
def type_hash(type_name: str, distro: str = "jazzy") -> str:
    """The type's hash as rmw_zenoh puts it in keys and tokens: RIHS01 (Jazzy), or
    Humble's placeholder (Humble's messages have none)."""
    return NO_TYPE_HASH if distro == "humble" else str(_store().hash_rihs01(type_name))


@functools.cache
def msgdef(type_name: str) -> str:
    """The type's concatenated `.msg` definition (rosbag2's `ros2msg` schema text)."""
    return str(_store().generate_msgdef(type_name, ros_version=2)[0])


def encode(msg: Any) -> bytes:
    """CDR, little-endian, with its 4-byte encapsulation header (what rmw_zenoh puts)."""
    return bytes(_store().serialize_cdr(msg, msg.__msgtype__))


def decode(type_name: str, raw: bytes) -> Any:
    return _store().deserialize_cdr(raw, type_name)


def to_dict(msg: Any) -> Any:
    """A decoded message as plain JSON values (what `mesh echo --json` prints)."""
    fields = getattr(msg, "__dataclass_fields__", None)
    if fields is not None:
        return {name: to_dict(getattr(msg, name)) for name in fields if name != "__msgtype__" and not name.isupper()}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [to_dict(v) for v in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


def _header(ns: int, frame: str = FRAME) -> Any:
    Time = _t("builtin_interfaces/msg/Time")
    return _t("std_msgs/msg/Header")(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame)


def _pose(x: float, y: float, z: float = 0.0) -> Any:
    return _t("geometry_msgs/msg/Pose")(
        position=_t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=float(z)),
        orientation=_t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0),
    )


def pose_stamped(state: StateLike) -> Any:
    row, col = state.cell
    return _t(POSE_STAMPED)(header=_header(state.stamp_ns), pose=_pose(col, -row))


def magnetic_field(reading: ReadingLike) -> Any:
    covariance = np.zeros(9, dtype=np.float64)
    covariance[8] = reading.noise_t**2
    return _t(MAGNETIC_FIELD)(
        header=_header(reading.stamp_ns),
        magnetic_field=_t("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=-float(reading.field_t)),
        magnetic_field_covariance=covariance,
    )


def diagnostics(state: StateLike, fleet: str) -> Any:
    """One DiagnosticStatus: OK while it works, WARN once it refused input, STALE when offline."""
    Status = _t("diagnostic_msgs/msg/DiagnosticStatus")
    KeyValue = _t("diagnostic_msgs/msg/KeyValue")
    level = Status.STALE if state.status == "offline" else Status.WARN if state.rejected else Status.OK
    values = {
        "status": state.status,
        "cell": f"{state.cell[0]},{state.cell[1]}",
        "task_id": state.task_id or "",
        "goal": f"{state.goal[0]},{state.goal[1]}" if state.goal else "",
        "world": state.world or "",
        "seq": str(state.seq),
        **{f"rejected.{k}": str(v) for k, v in sorted(state.rejected.items())},
        **{f"decisions.{k}": str(v) for k, v in sorted(state.decisions.items())},
    }
    refused = sum(state.rejected.values())
    message = state.status + (f" (task {state.task_id})" if state.task_id else "")
    message += f"; {refused} inputs refused" if refused else ""
    status = Status(
        level=level,
        name=f"{namespace(fleet)}/{state.id}",
        message=message,
        hardware_id=state.id,
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )
    return _t(DIAGNOSTICS)(header=_header(state.stamp_ns), status=[status])


def occupancy_grid(world: Any, ns: int) -> Any:
    """The map at one metre a cell; grid row 0 is the map's bottom row (y grows upwards)."""
    rows, cols = world.rows, world.cols
    blocked = np.asarray(world.blocked, dtype=bool)
    data = np.where(blocked[::-1, :], 100, 0).astype(np.int8).ravel()
    info = _t("nav_msgs/msg/MapMetaData")(
        map_load_time=_header(ns).stamp,
        resolution=1.0,
        width=cols,
        height=rows,
        origin=_pose(-0.5, -(rows - 1) - 0.5),
    )
    return _t(OCCUPANCY_GRID)(header=_header(ns), info=info, data=data)


def fleet_markers(states: Sequence[StateLike], ns: int) -> Any:
    """A sphere and a label per qubot (marker ids from the qubot's order in the list)."""
    Marker = _t("visualization_msgs/msg/Marker")
    Vector3 = _t("geometry_msgs/msg/Vector3")
    Color = _t("std_msgs/msg/ColorRGBA")
    Duration = _t("builtin_interfaces/msg/Duration")
    markers = []
    for i, state in enumerate(sorted(states, key=lambda s: s.id)):
        row, col = state.cell
        r, g, b, a = _STATUS_RGBA.get(state.status, _STATUS_RGBA["offline"])
        common = dict(
            header=_header(ns),
            action=Marker.ADD,
            lifetime=Duration(sec=3, nanosec=0),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=_t("sensor_msgs/msg/CompressedImage")(header=_header(ns), format="", data=np.zeros(0, np.uint8)),
            uv_coordinates=[],
            mesh_resource="",
            mesh_file=_t("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
            color=Color(r=r, g=g, b=b, a=a),
        )
        markers.append(
            Marker(
                ns="qubots",
                id=2 * i,
                type=Marker.SPHERE,
                pose=_pose(col, -row, 0.45),
                scale=Vector3(x=0.8, y=0.8, z=0.8),
                text="",
                **common,
            )
        )
        label = state.id + (f" [{state.task_id}]" if state.task_id else "")
        markers.append(
            Marker(
                ns="labels",
                id=2 * i + 1,
                type=Marker.TEXT_VIEW_FACING,
                pose=_pose(col, -row + 0.6, 1.1),
                scale=Vector3(x=0.0, y=0.0, z=0.4),
                text=label,
                **common,
            )
        )
    return _t(MARKER_ARRAY)(markers=markers)


@dataclass(frozen=True)
class QubotTopics:
    pose: Topic
    sensors: dict[str, Topic]
    diagnostics: Topic


def qubot_topics(fleet: str, qubot: str, distro: str = "jazzy") -> QubotTopics:
    base = f"{namespace(fleet)}/{qubot}"
    return QubotTopics(
        pose=Topic(f"{base}/pose", POSE_STAMPED, type_hash(POSE_STAMPED, distro)),
        sensors={s: Topic(f"{base}/{s}", MAGNETIC_FIELD, type_hash(MAGNETIC_FIELD, distro)) for s in SENSORS},
        diagnostics=Topic("/diagnostics", DIAGNOSTICS, type_hash(DIAGNOSTICS, distro)),
    )


@dataclass(frozen=True)
class FleetTopics:
    map: Topic
    markers: Topic

    @classmethod
    def of(cls, fleet: str, distro: str = "jazzy") -> FleetTopics:
        base = namespace(fleet)
        return cls(
            map=Topic(f"{base}/map", OCCUPANCY_GRID, type_hash(OCCUPANCY_GRID, distro), LATCHED_QOS),
            markers=Topic(f"{base}/fleet", MARKER_ARRAY, type_hash(MARKER_ARRAY, distro), DEFAULT_QOS),
        )
