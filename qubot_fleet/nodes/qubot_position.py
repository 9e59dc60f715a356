"""Where a qubot stands, kept on disk so a restarted process resumes in the same cell.

Why: a real robot that reboots is still where it was; a simulated one that came back at
its start cell would jump onto a cell the traffic schedule may have granted to another
qubot. The cell is written after each move and before the move is announced (the state
goes out after `save` returns), so a crash between the two resumes at the cell the
schedule still holds for it. Written to a temporary file and renamed: never half a file.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from qubot_fleet.world.grid import Cell, World

log = logging.getLogger("qubot_fleet.qubot")

__all__ = ["PositionFile"]


class PositionFile:
    def __init__(self, path: str | Path, world: World) -> None:
        self.path = Path(path)
        self.world = world
        self.errors = 0

    def load(self) -> Cell | None:
        """The cell saved on this map, or None (no file, another map, or unreadable: logged)."""
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            log.warning("position file %s unreadable (%s): starting at the start cell", self.path, exc)
            return None
        try:
            cell = (int(data["cell"][0]), int(data["cell"][1]))
        except (KeyError, TypeError, ValueError, IndexError):
            log.warning("position file %s holds no cell: starting at the start cell", self.path)
            return None
        if data.get("world") != self.world.name or not self.world.is_free(cell):
            log.warning("position file %s is for another map or a blocked cell: starting at the start cell", self.path)
            return None
        return cell

    def save(self, cell: Cell) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            tmp.write_text(json.dumps({"world": self.world.name, "cell": list(cell)}), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:  # a full disk costs the resume point, never the move
            self.errors += 1
            if self.errors == 1:
                log.warning("position file %s not written: %s", self.path, exc)
