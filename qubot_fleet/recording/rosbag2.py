"""`replay export --format rosbag2`: a recording as the bag a ROS 2 user opens.

Why the same messages as `--ros2`: a bag should show what a live ROS 2 graph showed, so
every QubotState becomes the qubot's PoseStamped (and, once a second, its diagnostics),
every SensorReading its MagneticField, the map one latched OccupancyGrid at the start and
the fleet a MarkerArray twice a second, on the topics `--ros2` uses (`ros2.messages`), at
the recording's log times. The bag is rosbag2's MCAP storage (metadata.yaml beside one
MCAP file, `ros2msg` schemas, `cdr` messages), written by rosbags.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode
from qubot_fleet.recording.layout import fleet_and_world
from qubot_fleet.recording.reader import Recording
from qubot_fleet.ros2 import messages as rm
from qubot_fleet.ros2.graph import Topic

__all__ = ["export_rosbag2"]


class _Bag:
    def __init__(self, folder: Path) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self._writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def _connection(self, topic: Topic) -> Any:
        conn = self._connections.get(topic.name)
        if conn is None:
            from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

            never = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)
            qos = Qos(
                history=QosHistory.KEEP_LAST,
                depth=1 if topic.latched else 10,
                reliability=QosReliability.RELIABLE,
                durability=QosDurability.TRANSIENT_LOCAL if topic.latched else QosDurability.VOLATILE,
                deadline=never,
                lifespan=never,
                liveliness=QosLiveliness.AUTOMATIC,
                liveliness_lease_duration=never,
                avoid_ros_namespace_conventions=False,
            )
            conn = self._connections[topic.name] = self._writer.add_connection(
                topic.name,
                topic.type_name,
                msgdef=rm.msgdef(topic.type_name),
                rihs01=topic.type_hash,
                offered_qos_profiles=[qos],
            )
        return conn

    def write(self, topic: Topic, ns: int, msg: Any) -> None:
        self._writer.write(self._connection(topic), ns, rm.encode(msg))
        self.counts[topic.name] = self.counts.get(topic.name, 0) + 1

    def close(self) -> None:
        self._writer.close()


def export_rosbag2(rec: Recording, out_dir: str) -> dict[str, int]:
    """Write the bag into `out_dir` (which must not exist); returns {topic: messages}."""
    folder = Path(out_dir)
    if folder.exists():
        raise FileExistsError(f"{out_dir} exists (a rosbag2 is a new folder)")
    bag = _Bag(folder)
    try:
        fleet, world = fleet_and_world(rec)
        fleet_topics = rm.FleetTopics.of(fleet)
        latest: dict[str, m.QubotState] = {}
        last_diag: dict[str, int] = {}
        next_markers: int | None = None
        for item in rec.messages():
            ch = item.channel
            if ch.role != "sample" or ch.type_name not in ("QubotState", "SensorReading"):
                continue
            ns = item.log_time
            if world is not None:
                bag.write(fleet_topics.map, ns, rm.occupancy_grid(world, ns))
                world = None
            try:
                if ch.type_name == "SensorReading":
                    reading = decode(item.data, m.SensorReading)
                    bag.write(
                        rm.qubot_topics(fleet, reading.qubot).sensors[reading.sensor], ns, rm.magnetic_field(reading)
                    )
                    continue
                msg = decode(item.data, m.QubotState)
            except DecodeError:
                continue  # `replay info` counts what does not decode; a bag holds what does
            topics = rm.qubot_topics(fleet, msg.id)
            bag.write(topics.pose, ns, rm.pose_stamped(msg))
            if msg.id not in last_diag or ns - last_diag[msg.id] >= rm.DIAGNOSTICS_PERIOD_NS or msg.status == "offline":
                bag.write(topics.diagnostics, ns, rm.diagnostics(msg, fleet))
                last_diag[msg.id] = ns
            latest[msg.id] = msg
            if next_markers is None or ns >= next_markers:
                bag.write(fleet_topics.markers, ns, rm.fleet_markers(list(latest.values()), ns))
                next_markers = ns + rm.MARKERS_PERIOD_NS
    finally:
        bag.close()
    return dict(bag.counts)
