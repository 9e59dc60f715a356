"""What Foxglove draws: the map, the qubots and their goals as a 3-D scene, and a log
(the traffic schedule's grants and waits are `traffic_scene.py`'s layer of the scene).

Why derived channels: a recording of raw QubotState JSON shows only numbers in
Foxglove; the same file with `foxglove.SceneUpdate` shows the qubots moving on the map
without any plugin. Cell (row, col) is drawn at x = col, y = -row in frame `map`, so the
map reads as it does in its text file when viewed from above.
"""

from __future__ import annotations

import json
from collections import deque
from types import ModuleType
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.recording.scene_parts import box as _box
from qubot_fleet.recording.scene_parts import colour as _colour
from qubot_fleet.recording.scene_parts import entity as _entity
from qubot_fleet.recording.scene_parts import pose as _pose
from qubot_fleet.recording.scene_parts import stamp
from qubot_fleet.recording.traffic_scene import TrafficLayer

_orjson: ModuleType | None
try:  # optional: an accelerator only, never required
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

WALL_REFRESH_NS = 5_000_000_000  # walls re-sent so a seek in Foxglove still shows the map
QUBOT_REFRESH_NS = 1_000_000_000  # an unchanged qubot is re-drawn once a second
QUBOT_MIN_NS = 100_000_000  # and a changing one at most ten times a second (a viewer gains nothing more)

LOG_DEBUG, LOG_INFO, LOG_WARNING, LOG_ERROR = 1, 2, 3, 4

_STATUS_COLOURS = {
    "idle": (0.20, 0.75, 0.30, 1.0),
    "busy": (1.00, 0.55, 0.10, 1.0),
    "offline": (0.50, 0.50, 0.50, 0.6),
}
_WALL = (0.25, 0.27, 0.33, 1.0)
_GOAL = (0.95, 0.85, 0.10, 0.55)
_MAP_GOAL = (0.20, 0.45, 1.00, 0.45)
_ANOMALY = (0.90, 0.10, 0.10, 0.85)
TRAIL_CELLS = 500  # the path so far: each qubot's last 500 drawn cells


class SceneBuilder:
    """Turns the recorded traffic into SceneUpdate and Log messages (plain dicts).

    `world` is a learning World (or None: then only the qubots are drawn, until a
    QubotState names a shipped world that can be loaded).
    """

    def __init__(self, world: Any = None) -> None:
        self.world = world
        self._world_tried: set[str] = set()
        self._last_walls_ns: int | None = None
        self._goals: set[str] = set()
        self._drawn: dict[str, tuple[Any, int]] = {}  # qubot -> (what was drawn, when)
        self._pending: dict[str, tuple[m.QubotState, int]] = {}  # changed too soon after a draw
        self._trails: dict[str, deque[tuple[int, int]]] = {}  # each qubot's path so far (as drawn)
        self._anomalies: set[tuple[int, int]] = set()
        self._traffic = TrafficLayer()

    def reset(self) -> None:
        """A new file starts: the walls and every qubot are drawn again in it."""
        self._last_walls_ns = None
        self._drawn.clear()
        self._pending.clear()

    def _maybe_load_world(self, name: str | None) -> None:
        if self.world is not None or not name or name in self._world_tried:
            return
        self._world_tried.add(name)
        try:
            from qubot_fleet.world.grid import load_world, shipped_worlds

            # Only shipped names: a remote message must never make the recorder open a path.
            if name in shipped_worlds():
                self.world = load_world(name)
        except Exception:  # an unknown world name only costs the walls in the picture
            self.world = None

    def map_entity(self, ns: int) -> dict[str, Any] | None:
        world = self.world
        if world is None:
            return None
        cubes = [
            _box(r, c, 0.5, (1.0, 1.0, 1.0), _WALL)
            for r in range(world.rows)
            for c in range(world.cols)
            if world.blocked[r, c]
        ]
        gr, gc = world.goal
        cubes.append(_box(gr, gc, 0.02, (0.9, 0.9, 0.04), _MAP_GOAL))
        floor = _box(
            (world.rows - 1) / 2, (world.cols - 1) / 2, -0.01, (world.cols, world.rows, 0.02), (0.92, 0.92, 0.92, 1.0)
        )
        cubes.insert(0, floor)
        texts = [
            {
                "pose": _pose(-1.0, 0.0, 0.5),
                "billboard": True,
                "font_size": 14.0,
                "scale_invariant": True,
                "color": _colour((0.1, 0.1, 0.1, 1.0)),
                "text": str(getattr(world, "name", "map")),
            }
        ]
        return _entity(
            "map", ns, cubes=cubes, texts=texts, metadata=[{"key": "world", "value": str(getattr(world, "name", ""))}]
        )

    def walls_due(self, ns: int) -> dict[str, Any] | None:
        """A SceneUpdate with the map, when it has not been sent for a while (else None)."""
        if self.world is None:
            return None
        if self._last_walls_ns is not None and ns - self._last_walls_ns < WALL_REFRESH_NS:
            return None
        entity = self.map_entity(ns)
        if entity is None:
            return None
        self._last_walls_ns = ns
        return {"deletions": [], "entities": [entity]}

    def on_state(self, state: m.QubotState, ns: int) -> list[dict[str, Any]]:
        """SceneUpdates for one QubotState: the map if due, then the qubot and its goal."""
        self._maybe_load_world(state.world)
        trail = self._trails.setdefault(state.id, deque(maxlen=TRAIL_CELLS))
        if not trail or trail[-1] != tuple(state.cell):
            trail.append((int(state.cell[0]), int(state.cell[1])))
        if len(self._trails) > 10_000:  # bounded, whatever ids a peer invents
            self._trails.pop(next(iter(self._trails)))
        out: list[dict[str, Any]] = []
        walls = self.walls_due(ns)
        if walls is not None:
            out.append(walls)
        # Drawing costs more than recording: a qubot is re-drawn when it changes (at most
        # every 100 ms; a change that comes sooner waits in `pending`, drawn by the next
        # state or by `take_pending` at the recorder's next flush), and otherwise once a
        # second, so a seek in Foxglove finds it within a second.
        self._traffic.see(state)
        look = self._look(state)
        drawn = self._drawn.get(state.id)
        if walls is None and drawn is not None:
            since = ns - drawn[1]
            if drawn[0] == look and since < QUBOT_REFRESH_NS:
                self._pending.pop(state.id, None)  # back where it was drawn: nothing to catch up
                return out
            if since < QUBOT_MIN_NS:
                self._pending[state.id] = (state, ns)
                return out
        out.append(self._draw(state, ns, look))
        return out

    def _look(self, state: m.QubotState) -> Any:
        """What a draw shows (with its grants and wait): the same look is not re-drawn soon."""
        goal = tuple(state.goal) if state.goal else None
        return (tuple(state.cell), state.status, state.task_id, goal, self._traffic.look(state))

    def take_pending(self) -> list[tuple[dict[str, Any], int]]:
        """The draws held back by the rate limit, each with its state's log time."""
        pending, self._pending = self._pending, {}
        out = []
        for state, ns in pending.values():
            look = self._look(state)
            out.append((self._draw(state, ns, look), ns))
        return out

    def _draw(self, state: m.QubotState, ns: int, look: Any) -> dict[str, Any]:
        self._pending.pop(state.id, None)
        self._drawn[state.id] = (look, ns)
        r, c = state.cell
        rgba = _STATUS_COLOURS.get(state.status, _STATUS_COLOURS["offline"])
        label = state.id + (f" [{state.task_id}]" if state.task_id else "")
        qubot = _entity(
            f"qubot/{state.id}",
            ns,
            spheres=[_box(r, c, 0.45, (0.8, 0.8, 0.8), rgba)],
            texts=[
                {
                    "pose": _pose(r - 0.6, c, 1.1),
                    "billboard": True,
                    "font_size": 12.0,
                    "scale_invariant": True,
                    "color": _colour((0.0, 0.0, 0.0, 1.0)),
                    "text": label,
                }
            ],
            metadata=[
                {"key": "status", "value": state.status},
                {"key": "seq", "value": str(state.seq)},
                {"key": "task_id", "value": state.task_id or ""},
            ],
        )
        entities = [qubot]
        trail = self._trails.get(state.id)
        if trail and len(trail) > 1:
            line = {
                "type": 0,
                "pose": _pose(0.0, 0.0, 0.0),
                "thickness": 0.08,
                "scale_invariant": False,
                "points": [{"x": float(c), "y": -float(r), "z": 0.05} for r, c in trail],
                "color": _colour((rgba[0], rgba[1], rgba[2], 0.6)),
                "colors": [],
                "indices": [],
            }
            entities.append(_entity(f"path/{state.id}", ns, lines=[line]))
        shown, deletions = self._traffic.draw(state, ns)
        entities.extend(shown)
        goal_id = f"goal/{state.id}"
        if state.goal is not None:
            gr, gc = state.goal
            entities.append(_entity(goal_id, ns, cubes=[_box(gr, gc, 0.05, (0.7, 0.7, 0.1), _GOAL)]))
            self._goals.add(goal_id)
        elif goal_id in self._goals:
            self._goals.discard(goal_id)
            deletions.append({"timestamp": stamp(ns), "type": 0, "id": goal_id})
        return {"deletions": deletions, "entities": entities}

    def on_anomalies(self, qubot: str, cells: list[Any], ns: int) -> dict[str, Any] | None:
        """Anomalies a survey found: a red marker on each new cell (kept for the whole run)."""
        new = []
        for cell in cells[:1000]:
            ok = isinstance(cell, (list, tuple)) and len(cell) == 2 and all(isinstance(v, int) for v in cell)
            if ok and (cell[0], cell[1]) not in self._anomalies and len(self._anomalies) < 100_000:
                self._anomalies.add((cell[0], cell[1]))
                new.append(_box(cell[0], cell[1], 0.3, (0.35, 0.35, 0.6), _ANOMALY))
        if not new:
            return None
        entity = _entity(f"anomaly/{qubot}/{ns}", ns, cylinders=new)
        entity["metadata"] = [{"key": "found_by", "value": qubot}]
        return {"deletions": [], "entities": [entity]}

    def on_qubot_gone(self, qubot: str, ns: int) -> dict[str, Any]:
        self._goals.discard(f"goal/{qubot}")
        self._trails.pop(qubot, None)
        self._drawn.pop(qubot, None)
        self._pending.pop(qubot, None)
        return {
            "deletions": [
                {"timestamp": stamp(ns), "type": 0, "id": f"qubot/{qubot}"},
                {"timestamp": stamp(ns), "type": 0, "id": f"goal/{qubot}"},
                {"timestamp": stamp(ns), "type": 0, "id": f"path/{qubot}"},
                *self._traffic.gone(qubot, ns),
            ],
            "entities": [],
        }


def dumps(obj: Any) -> bytes:
    """Compact JSON; orjson when it is installed (several times faster), else the stdlib."""
    if _orjson is not None:
        return _orjson.dumps(obj)
    return json.dumps(obj, separators=(",", ":")).encode()


def log_record(ns: int, level: int, message: str, name: str) -> dict[str, Any]:
    return {"timestamp": stamp(ns), "level": level, "message": message, "name": name, "file": "", "line": 0}


def describe_event(event: m.TaskEvent) -> tuple[int, str]:
    level = (
        LOG_ERROR if event.event == "failed" else LOG_WARNING if event.event in ("canceled", "rejected") else LOG_INFO
    )
    text = f"task {event.task_id} {event.event} (attempt {event.attempt})"
    if event.error:
        text += f": {event.error}"
    if event.result:
        text += f" result={_short(event.result)}"
    return level, text


def describe_record(record: m.TaskRecord) -> tuple[int, str]:
    level = LOG_ERROR if record.state == "failed" else LOG_INFO
    text = f"task {record.task_id} ({record.kind}) {record.state}"
    if record.qubot:
        text += f" on {record.qubot}"
    if record.error:
        text += f": {record.error}"
    return level, text


def _short(value: Any, limit: int = 160) -> str:
    text = json.dumps(value, separators=(",", ":"), default=str)
    return text if len(text) <= limit else text[: limit - 3] + "..."
