"""The traffic schedule in the scene: each qubot's granted cells, and who waits for whom.

Why drawn from the qubots' own states: a QubotState carries its traffic view (cells
granted and not yet entered, the qubot it waits for and the cell), so the recording's
scene and the live view show the schedule as each qubot honoured it, with no second
source to disagree with. Grants are translucent squares in the qubot's own colour (a
stable hash of its id: the same colour in every file); a wait is an arrow in the
waiter's colour from the waiter to the holder's latest cell.
"""

from __future__ import annotations

import math
import zlib
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.recording.scene_parts import Rgba, box, colour, deletion, entity, pose

GRANT_ALPHA = 0.35  # translucent: the floor and the path show through a grant
MAX_CELLS = 10_000  # qubots whose place is remembered, whatever ids a peer invents
PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.12, 0.47, 0.71),
    (0.84, 0.15, 0.16),
    (0.17, 0.63, 0.17),
    (0.58, 0.40, 0.74),
    (0.55, 0.34, 0.29),
    (0.89, 0.47, 0.76),
    (0.09, 0.75, 0.81),
    (0.74, 0.74, 0.13),
    (1.00, 0.50, 0.05),
    (0.40, 0.40, 0.40),
)

Cell = tuple[int, int]


def qubot_colour(qubot: str, alpha: float = 1.0) -> Rgba:
    """A qubot's own colour: its id hashed into a ten-colour palette."""
    r, g, b = PALETTE[zlib.crc32(qubot.encode()) % len(PALETTE)]
    return (r, g, b, alpha)


def grant_id(qubot: str) -> str:
    return f"granted/{qubot}"


def wait_id(qubot: str) -> str:
    return f"wait/{qubot}"


def _arrow(src: Cell, dst: Cell, rgba: Rgba) -> dict[str, Any]:
    """An arrow over the floor from src towards dst, stopping short of dst's sphere; an
    arrow pointing down onto src when the two are one cell."""
    dx, dy = float(dst[1] - src[1]), -float(dst[0] - src[0])  # the scene's axes: x = col, y = -row
    length = math.hypot(dx, dy)
    yaw = math.atan2(dy, dx) if length else 0.0
    pitch = 0.0 if length else math.pi / 2  # +x turned to -z
    at = pose(src[0], src[1], 0.9 if length else 1.6)
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    at["orientation"] = {"x": -sy * sp, "y": cy * sp, "z": sy * cp, "w": cy * cp}  # yaw about z, then pitch
    return {
        "pose": at,
        "shaft_length": max(length - 0.55, 0.2),
        "shaft_diameter": 0.08,
        "head_length": 0.25,
        "head_diameter": 0.22,
        "color": colour(rgba),
    }


class TrafficLayer:
    """The grant squares and wait arrows of every qubot, and what must be deleted when
    they go. `see` every state (so an arrow knows where its holder stands); `draw` the
    ones the scene draws."""

    def __init__(self) -> None:
        self._cells: dict[str, Cell] = {}
        self._shown: set[str] = set()

    def see(self, state: m.QubotState) -> None:
        self._cells[state.id] = (int(state.cell[0]), int(state.cell[1]))
        if len(self._cells) > MAX_CELLS:
            self._cells.pop(next(iter(self._cells)))

    def _target(self, view: m.TrafficView) -> Cell | None:
        target = self._cells.get(view.waiting_for) if view.waiting_for else None
        if target is None and view.wait_cell is not None:
            target = (int(view.wait_cell[0]), int(view.wait_cell[1]))
        return target

    def look(self, state: m.QubotState) -> Any:
        """What a draw of this state shows: equal looks need no re-draw."""
        view = state.traffic
        if view is None:
            return None
        return (tuple(tuple(c) for c in view.granted), view.waiting_for, self._target(view))

    def draw(self, state: m.QubotState, ns: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """(entities, deletions) for one qubot's traffic view."""
        entities: list[dict[str, Any]] = []
        deletions: list[dict[str, Any]] = []
        view = state.traffic
        gid, wid = grant_id(state.id), wait_id(state.id)
        if view is not None and view.granted:
            tint = qubot_colour(state.id, GRANT_ALPHA)
            cubes = [box(r, c, 0.03, (0.9, 0.9, 0.06), tint) for r, c in view.granted]
            meta = [{"key": "granted", "value": " ".join(f"{r},{c}" for r, c in view.granted)}]
            entities.append(entity(gid, ns, cubes=cubes, metadata=meta))
            self._shown.add(gid)
        elif gid in self._shown:
            self._shown.discard(gid)
            deletions.append(deletion(gid, ns))
        target = self._target(view) if view is not None else None
        if view is not None and target is not None:
            here = (int(state.cell[0]), int(state.cell[1]))
            who = f" for {view.waiting_for}" if view.waiting_for else ""
            label = {
                "pose": pose((here[0] + target[0]) / 2, (here[1] + target[1]) / 2, 1.3),
                "billboard": True,
                "font_size": 11.0,
                "scale_invariant": True,
                "color": colour((0.1, 0.1, 0.1, 1.0)),
                "text": f"waits {view.waited_ms / 1000:.1f} s{who}",
            }
            meta = [
                {"key": "waiting_for", "value": view.waiting_for or ""},
                {"key": "wait_cell", "value": f"{view.wait_cell[0]},{view.wait_cell[1]}" if view.wait_cell else ""},
                {"key": "waited_ms", "value": str(view.waited_ms)},
            ]
            arrow = _arrow(here, target, qubot_colour(state.id, 0.9))
            entities.append(entity(wid, ns, arrows=[arrow], texts=[label], metadata=meta))
            self._shown.add(wid)
        elif wid in self._shown:
            self._shown.discard(wid)
            deletions.append(deletion(wid, ns))
        return entities, deletions

    def gone(self, qubot: str, ns: int) -> list[dict[str, Any]]:
        """A qubot left the mesh: its grants and arrow go with it."""
        self._cells.pop(qubot, None)
        self._shown.discard(grant_id(qubot))
        self._shown.discard(wait_id(qubot))
        return [deletion(grant_id(qubot), ns), deletion(wait_id(qubot), ns)]
