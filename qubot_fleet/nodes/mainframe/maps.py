"""The maps qubots announce, by name: loaded once, for admission and the traffic schedule.

Why by name only: a name in a sample is a shipped map or the mainframe's own `--map`,
never a path a sample could point anywhere on the mainframe's disk.
"""

from __future__ import annotations

import threading
from typing import Any

from qubot_fleet.world.grid import load_world, shipped_worlds

__all__ = ["Maps"]


class Maps:
    """name -> World (None for a name that loads no map); safe from the loop and the desk."""

    def __init__(self, own: Any = None) -> None:
        self._own = own  # the mainframe's --map, if any
        self._maps: dict[str, Any] = {}
        self._lock = threading.Lock()

    def __call__(self, name: str | None) -> Any:
        if name is None:
            return None
        with self._lock:
            if name not in self._maps:
                if self._own is not None and getattr(self._own, "name", None) == name:
                    self._maps[name] = self._own
                else:
                    self._maps[name] = load_world(name) if name in shipped_worlds() else None
            return self._maps[name]
