"""The MAPF benchmark families (Stern et al., SoCS 2019) as shipped maps.

Why generated and shipped both: a map is cited by name (``random-32-32-10``) and must be
the same everywhere (every qubot, the mainframe and the recorder load it by name), so
the text files in ``data/worlds`` are what runs, and this module is how they were made:
a test rebuilds each one and compares it with the file, byte for byte.

* ``random-32-32-10``, ``random-32-32-20``: 32 x 32, 10% and 20% of the cells blocked,
  drawn uniformly without replacement from one seeded generator, as the benchmark's
  random maps. Only the largest 4-connected component stays free (smaller pockets are
  walled in), so every free cell reaches every other; the blocked share may therefore
  rise a little above the nominal one.
* ``warehouse``: shelf blocks two cells deep and ten long, one-cell aisles between
  every pair of shelf rows, one-cell cross aisles between the shelf columns, a
  one-cell corridor all round: the densest layout of a warehouse floor, where two
  qubots meeting head-on in an aisle must back out.

The start ``S`` (top-left-most free cell) and goal ``G`` (bottom-right-most) are what
the single-robot tasks use; multi-agent tasks draw their own cells.
"""

from __future__ import annotations

import numpy as np

from qubot_fleet.world.frontier import bfs_distances
from qubot_fleet.world.grid import World, parse_map

__all__ = ["MAPF_MAPS", "mapf_map_text", "random_map", "warehouse_map"]

RANDOM_SEED = 2019  # the seed of the shipped random maps (the benchmark's year)


def random_map(rows: int, cols: int, obstacles: float, seed: int, name: str | None = None) -> World:
    """A rows x cols map with round(obstacles * cells) blocked cells, then only its largest
    connected component left free."""
    if rows < 2 or cols < 2 or not 0.0 <= obstacles < 0.5:
        raise ValueError(f"need rows, cols >= 2 and obstacles in [0, 0.5), got {rows}x{cols}, {obstacles}")
    rng = np.random.default_rng(seed)
    blocked = np.zeros(rows * cols, dtype=bool)
    blocked[rng.choice(rows * cols, size=int(round(obstacles * rows * cols)), replace=False)] = True
    blocked = _largest_component(blocked.reshape(rows, cols))
    label = name or f"random-{rows}-{cols}-{round(obstacles * 100)}-s{seed}"
    header = f"# {label}: random_map({rows}, {cols}, obstacles={obstacles:g}, seed={seed}) (Stern et al. 2019 style)\n"
    return _world(label, blocked, header)


def warehouse_map(shelf_rows: int = 8, shelf_cols: int = 4, depth: int = 2, length: int = 10) -> World:
    """Shelf blocks (``depth`` x ``length``) in a shelf_rows x shelf_cols grid, one-cell
    aisles between them and round the edge."""
    rows = shelf_rows * (depth + 1) + 1
    cols = shelf_cols * (length + 1) + 1
    blocked = np.zeros((rows, cols), dtype=bool)
    for i in range(shelf_rows):
        for j in range(shelf_cols):
            r, c = 1 + i * (depth + 1), 1 + j * (length + 1)
            blocked[r : r + depth, c : c + length] = True
    header = (
        f"# warehouse: warehouse_map(shelf_rows={shelf_rows}, shelf_cols={shelf_cols}, depth={depth}, length={length}):"
        " shelves between one-cell aisles\n"
    )
    return _world("warehouse", blocked, header)


MAPF_MAPS = {
    "random-32-32-10": lambda: random_map(32, 32, 0.10, RANDOM_SEED, "random-32-32-10"),
    "random-32-32-20": lambda: random_map(32, 32, 0.20, RANDOM_SEED, "random-32-32-20"),
    "warehouse": warehouse_map,
}


def mapf_map_text(name: str) -> str:
    """The text of the shipped file ``data/worlds/<name>.txt``."""
    return MAPF_MAPS[name]().text


def _largest_component(blocked: np.ndarray) -> np.ndarray:
    free = ~blocked
    label = np.zeros(blocked.shape, dtype=np.int64)
    best, best_size = None, 0
    for r, c in zip(*np.nonzero(free)):
        if label[r, c]:
            continue
        region = np.isfinite(bfs_distances(free & (label == 0), [(int(r), int(c))]))
        label[region] = 1
        size = int(region.sum())
        if size > best_size:
            best, best_size = region, size
    if best is None:
        raise ValueError("the obstacles cover the whole map")
    return ~best


def _world(name: str, blocked: np.ndarray, header: str) -> World:
    rr, cc = np.nonzero(~blocked)
    first = min(zip(rr.tolist(), cc.tolist()))
    last = max(zip(rr.tolist(), cc.tolist()))
    grid = np.where(blocked, "#", ".")
    grid[first] = "S"
    grid[last] = "G"
    text = header + "\n".join("".join(row) for row in grid) + "\n"
    return parse_map(text, name=name)
