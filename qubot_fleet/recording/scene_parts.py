"""The pieces every Foxglove scene here is built of: stamps, colours, poses, boxes, entities.

Why a module of their own: the map and qubots (`foxglove.py`) and the traffic layer
(`traffic_scene.py`) draw in one frame with one convention, cell (row, col) at
x = col, y = -row in frame `map`, and that convention is written once, here.
"""

from __future__ import annotations

from typing import Any

FRAME = "map"

Rgba = tuple[float, float, float, float]


def stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def colour(rgba: Rgba) -> dict[str, float]:
    return dict(zip("rgba", rgba))


def pose(row: float, col: float, z: float) -> dict[str, Any]:
    return {
        "position": {"x": float(col), "y": -float(row), "z": float(z)},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def box(row: float, col: float, z: float, size: tuple[float, float, float], rgba: Rgba) -> dict[str, Any]:
    return {
        "pose": pose(row, col, z),
        "size": dict(zip("xyz", (float(s) for s in size))),
        "color": colour(rgba),
    }


def entity(entity_id: str, ns: int, **parts: Any) -> dict[str, Any]:
    out: dict[str, Any] = {
        "timestamp": stamp(ns),
        "frame_id": FRAME,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }
    out.update(parts)
    return out


def deletion(entity_id: str, ns: int) -> dict[str, Any]:
    """Delete one entity by id (SceneEntityDeletion type 0, MATCHING_ID)."""
    return {"timestamp": stamp(ns), "type": 0, "id": entity_id}
