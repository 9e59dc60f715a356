"""The Foxglove layout of a fleet: generated for the fleet it shows, never hand-kept.

Why generated: a layout names topics, and topics carry the fleet's name and its qubots'
ids; a fixed file showed `default`'s q01 only, whatever was served. Here the scene, the
task table, the log, a plot series per qubot and sensor (the field each reading implies,
in tesla, so SQUID and Hall share an axis), the mainframe's task counts by state (data
from the first second, before any survey) and a Service Call panel whose request has no
`request_id` (the server makes a fresh one per call, so each click is a new task). The
3-D panel offers click-to-navigate, and the Service Call panel is there, only where the
server takes calls (`goals`: a view with a token): a clicked point on `CLICK_TOPIC`
becomes a navigate task through the submit path.

The file format is the one Foxglove's "Import layout from file" reads (`configById` and
a split tree of panel ids); `deploy/foxglove/qubot-fleet.json` is this function's output
for a four-qubot `launch`, written by `qubot-fleet deploy foxglove-layout`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from qubot_fleet.contract.keys import Keys
from qubot_fleet.contract.messages import TASK_STATES
from qubot_fleet.recording.channels import LOG_TOPIC, SCENE_TOPIC, TASKS_TOPIC

__all__ = ["CLICK_TOPIC", "SENSOR_LABELS", "dumps", "fleet_layout", "recording_layout"]

CLICK_TOPIC = "/clicked_point"  # Foxglove's default for the 3-D panel's "publish point"
SENSOR_LABELS = {"squid": "SQUID", "hall": "QW Hall"}


def _goal_hint(world: Any) -> list[int]:
    if world is None:
        return [0, 3]
    return [int(world.goal[0]), int(world.goal[1])]


def fleet_layout(fleet: str, qubots: Sequence[str], world: Any = None, *, goals: bool = True) -> dict[str, Any]:
    """The layout as a JSON value; `world` (a grid World or None) centres the camera."""
    keys = Keys(fleet)
    rows, cols = (world.rows, world.cols) if world is not None else (13, 13)
    scene: dict[str, Any] = {
        "cameraState": {
            "distance": float(max(rows, cols) * 2.3),
            "perspective": False,
            "phi": 0,
            "thetaOffset": 0,
            "target": [(cols - 1) / 2, -(rows - 1) / 2, 0],
            "targetOffset": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.5,
            "far": 5000,
        },
        "followMode": "follow-none",
        "followTf": "map",
        "scene": {"enableStats": False},
        "transforms": {},
        "topics": {SCENE_TOPIC: {"visible": True}},
        "layers": {"grid": {"layerId": "foxglove.Grid", "visible": False, "frameLocked": True, "instanceId": "grid"}},
        "imageMode": {},
    }
    if goals:
        scene["publish"] = {"type": "point", "pointTopic": CLICK_TOPIC}
    paths = [
        {
            "value": f"{keys.qubot_sensor(q, sensor)}.field_t",
            "enabled": True,
            "timestampMethod": "receiveTime",
            "label": f"{q} {label}",
        }
        for q in sorted(qubots)
        for sensor, label in SENSOR_LABELS.items()
    ]
    request = {"kind": "navigate", "params": {"goal": _goal_hint(world)}}
    layout: dict[str, Any] = {
        "configById": {
            "3D!scene": scene,
            "Table!tasks": {"topicPath": f"{TASKS_TOPIC}.tasks"},
            "RosOut!log": {"searchTerms": [], "minLogLevel": 1, "topicToRender": LOG_TOPIC, "nameFilter": {}},
            "Plot!sensor": {
                "title": f"{fleet}: field at each reading (T)",
                "paths": paths,
                "showXAxisLabels": True,
                "showYAxisLabels": True,
                "showLegend": True,
                "legendDisplay": "floating",
                "isSynced": True,
                "xAxisVal": "timestamp",
                "sidebarDimension": 240,
            },
            "Plot!tasks": {
                "title": f"{fleet}: tasks by state",
                "paths": [
                    {
                        "value": f"{keys.mainframe_state}.tasks.{state}",
                        "enabled": True,
                        "timestampMethod": "receiveTime",
                        "label": state,
                    }
                    for state in TASK_STATES
                ],
                "showXAxisLabels": True,
                "showYAxisLabels": True,
                "showLegend": True,
                "legendDisplay": "floating",
                "isSynced": True,
                "xAxisVal": "timestamp",
                "sidebarDimension": 240,
            },
            "CallService!submit": {
                "serviceName": "submit",
                "requestPayload": json.dumps(request, indent=2),
                "layout": "vertical",
            },
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": _split(goals),
    }
    if not goals:  # a read-only view takes no calls: the layout offers none
        del layout["configById"]["CallService!submit"]
    return layout


def _split(calls: bool) -> dict[str, Any]:
    """The panels' arrangement; the Service Call panel only where the server takes calls."""
    log: Any = (
        {"first": "RosOut!log", "second": "CallService!submit", "direction": "column", "splitPercentage": 60}
        if calls
        else "RosOut!log"
    )
    return {
        "first": {
            "first": "3D!scene",
            "second": {"first": "Plot!sensor", "second": "Plot!tasks", "direction": "row", "splitPercentage": 60},
            "direction": "column",
            "splitPercentage": 65,
        },
        "second": {
            "first": "Table!tasks",
            "second": log,
            "direction": "column",
            "splitPercentage": 45,
        },
        "direction": "row",
        "splitPercentage": 60,
    }


def dumps(layout: dict[str, Any]) -> str:
    return json.dumps(layout, indent=2) + "\n"


def fleet_and_world(rec: Any) -> tuple[str, Any]:
    """The recording's fleet and map (by its shipped name only: a file never makes a
    reader open a path), from the mainframe's metadata."""
    from qubot_fleet.contract.keys import BadKey, check_id
    from qubot_fleet.world.grid import load_world, shipped_worlds

    fleet, world = "default", None
    for _name, md in rec.metadata():
        try:
            fleet = check_id(md.get("fleet", fleet), "fleet")
        except BadKey:
            pass
        if world is None and md.get("world", "") in shipped_worlds():
            world = load_world(md["world"])
    return fleet, world


def recording_layout(rec: Any) -> dict[str, Any]:
    """The layout of the fleet a recording holds: its fleet and map from the mainframe's
    metadata, its qubots from the liveliness tokens it saw; no click-to-navigate (a
    replay takes no tasks)."""
    from qubot_fleet.contract.keys import BadKey, parse_key

    fleet, world = fleet_and_world(rec)
    qubots: set[str] = set()
    for item in rec.messages(topics=lambda c: c.role == "liveliness"):
        value = item.decoded()
        key = value.get("key") if isinstance(value, dict) else None
        try:
            parsed = parse_key(key) if isinstance(key, str) else None
        except BadKey:
            parsed = None
        if parsed is not None and parsed.kind == "qubot_token" and parsed.fleet == fleet and len(qubots) < 1024:
            qubots.add(str(parsed.qubot))
    return fleet_layout(fleet, sorted(qubots), world, goals=False)
