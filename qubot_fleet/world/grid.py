"""Grid worlds: the map format, the dynamics every learner and robot shares, BFS helpers.

Why one module: the learners, the robot's actuator and the experiment must agree on
exactly one rule for what a move does, so the rule lives here and nowhere else.

Map format (the header of ``rooms_with_corridor.txt`` describes it too):

* Lines before the grid that start with ``#`` followed by a space or tab (or a bare
  ``#`` line) are comments; blank lines before the grid are skipped.  A grid row never
  contains a space, so a wall row such as ``#####`` is never mistaken for a comment.
* Grid characters: ``#`` blocked, ``.`` free, ``S`` the start (free), ``G`` the goal
  (free).  Exactly one ``S`` and one ``G``.  All rows have the same length; trailing
  whitespace is ignored, and blank lines after the grid end it.
* Cells are ``(row, col)``, 0-based from the top-left, as on the wire.

Dynamics: the actions are up, down, left, right.  A move into a blocked cell or off the
grid is not executed (the robot stays where it is) and the step still counts.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ACTIONS",
    "DELTAS",
    "Cell",
    "MapError",
    "World",
    "as_cell",
    "load_world",
    "parse_map",
    "shipped_worlds",
]

Cell = tuple[int, int]

ACTIONS: tuple[str, ...] = ("up", "down", "left", "right")
DELTAS: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))

_GRID_CHARS = frozenset("#.SG")


class MapError(ValueError):
    """A malformed map.  ``line`` and ``column`` are 1-based positions in the map text."""

    def __init__(self, name: str, line: int, column: int, problem: str) -> None:
        self.name = name
        self.line = line
        self.column = column
        self.problem = problem
        super().__init__(f"{name}: line {line}, column {column}: {problem}")


@dataclass(frozen=True, eq=False)
class World:
    """An immutable grid world; ``blocked[r, c]`` is True for a wall cell.

    ``text`` is the original map text, so recordings can carry the exact map.  The
    derived tables (``transitions``) are computed once: the learners index them with
    flattened state numbers ``s = row * cols + col``.
    """

    name: str
    blocked: np.ndarray
    start: Cell
    goal: Cell
    text: str = ""
    transitions: np.ndarray = field(init=False, repr=False)
    moved: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        blocked = np.array(self.blocked, dtype=np.bool_, copy=True)
        if blocked.ndim != 2 or blocked.size == 0:
            raise ValueError(f"blocked must be a non-empty 2-D array, got shape {blocked.shape}")
        blocked.setflags(write=False)
        object.__setattr__(self, "blocked", blocked)
        object.__setattr__(self, "start", as_cell(self.start, "start"))
        object.__setattr__(self, "goal", as_cell(self.goal, "goal"))
        for label, cell in (("start", self.start), ("goal", self.goal)):
            if not self.is_free(cell):
                raise ValueError(f"{label} {cell} is blocked or off the grid")
        rows, cols = blocked.shape
        trans = np.empty((rows * cols, len(ACTIONS)), dtype=np.int64)
        moved = np.zeros((rows * cols, len(ACTIONS)), dtype=np.bool_)
        for r in range(rows):
            for c in range(cols):
                s = r * cols + c
                for a, (dr, dc) in enumerate(DELTAS):
                    nr, nc = r + dr, c + dc
                    ok = 0 <= nr < rows and 0 <= nc < cols and not blocked[nr, nc]
                    trans[s, a] = nr * cols + nc if ok else s
                    moved[s, a] = ok
        trans.setflags(write=False)
        moved.setflags(write=False)
        object.__setattr__(self, "transitions", trans)
        object.__setattr__(self, "moved", moved)

    # -- shape and indexing ---------------------------------------------------------
    @property
    def rows(self) -> int:
        return int(self.blocked.shape[0])

    @property
    def cols(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def n_states(self) -> int:
        """Number of cells (blocked ones included: they are just never visited)."""
        return self.rows * self.cols

    def index(self, cell: Cell) -> int:
        """Flattened state number of a cell (row-major)."""
        r, c = as_cell(cell, "cell")
        if not (0 <= r < self.rows and 0 <= c < self.cols):
            raise ValueError(f"cell {cell} is off the {self.rows}x{self.cols} grid")
        return r * self.cols + c

    def cell(self, index: int) -> Cell:
        """Inverse of :meth:`index`."""
        r, c = divmod(int(index), self.cols)
        return (r, c)

    def free_cells(self) -> list[Cell]:
        return [(int(r), int(c)) for r, c in zip(*np.nonzero(~self.blocked))]

    # -- dynamics ---------------------------------------------------------------------
    def is_free(self, cell: Cell) -> bool:
        """True when the cell is on the grid and not blocked."""
        r, c = cell
        return 0 <= r < self.rows and 0 <= c < self.cols and not bool(self.blocked[r, c])

    def step(self, cell: Cell, action: str | int) -> Cell:
        """The cell after one move; a blocked or off-grid move leaves the robot in place."""
        a = action_index(action)
        dr, dc = DELTAS[a]
        target = (int(cell[0]) + dr, int(cell[1]) + dc)
        return target if self.is_free(target) else (int(cell[0]), int(cell[1]))

    def neighbours(self, cell: Cell) -> list[Cell]:
        """Free cells one executed move away, in ACTIONS order."""
        out = []
        for dr, dc in DELTAS:
            target = (cell[0] + dr, cell[1] + dc)
            if self.is_free(target):
                out.append(target)
        return out

    # -- search -----------------------------------------------------------------------
    def distances_to(self, goal: Cell | None = None, avoid: Collection[Cell] = ()) -> np.ndarray:
        """BFS cost-to-go in moves to ``goal`` (default the world's goal); inf if unreachable.

        Moves are reversible on a 4-connected grid, so the distance from the goal is
        also the distance to it. ``avoid``: cells taken as walls besides the map's own
        (a qubot routes around stopped qubots so).
        """
        goal = self.goal if goal is None else as_cell(goal, "goal")
        dist = np.full((self.rows, self.cols), np.inf)
        if not self.is_free(goal):
            return dist
        dist[goal] = 0.0
        queue = deque([goal])
        while queue:
            cur = queue.popleft()
            for nxt in self.neighbours(cur):
                if dist[nxt] == np.inf and nxt not in avoid:
                    dist[nxt] = dist[cur] + 1.0
                    queue.append(nxt)
        return dist

    def shortest_path(self, a: Cell | None = None, b: Cell | None = None) -> list[Cell]:
        """A shortest route of cells from a to b, both ends included (ties: ACTIONS order).

        Defaults are the world's start and goal.  Raises ValueError when b cannot be
        reached from a.  ``len(path) - 1`` is the number of moves.
        """
        a = self.start if a is None else as_cell(a, "a")
        b = self.goal if b is None else as_cell(b, "b")
        for label, cell in (("from", a), ("to", b)):
            if not self.is_free(cell):
                raise ValueError(f"shortest_path: {label} cell {cell} is blocked or off the grid")
        parent: dict[Cell, Cell | None] = {a: None}
        queue = deque([a])
        while queue:
            cur = queue.popleft()
            if cur == b:
                break
            for nxt in self.neighbours(cur):
                if nxt not in parent:
                    parent[nxt] = cur
                    queue.append(nxt)
        if b not in parent:
            raise ValueError(f"shortest_path: cell {b} cannot be reached from cell {a}")
        path = [b]
        while (prev := parent[path[-1]]) is not None:  # back to a, the one cell without a parent
            path.append(prev)
        return path[::-1]

    def optimal_moves(self, start: Cell | None = None, goal: Cell | None = None) -> int:
        """Number of moves on a shortest route (the optimum a learner should reach)."""
        return len(self.shortest_path(start, goal)) - 1


def action_index(action: str | int) -> int:
    """Accept an action name or index; a clear error otherwise."""
    if isinstance(action, str):
        try:
            return ACTIONS.index(action)
        except ValueError:
            raise ValueError(f"unknown action {action!r}; expected one of {ACTIONS}") from None
    a = int(action)
    if not 0 <= a < len(ACTIONS):
        raise ValueError(f"action index {action!r} out of range 0..{len(ACTIONS) - 1}")
    return a


def action_between(a: Cell, b: Cell) -> str:
    """The action name that moves from cell a to the adjacent cell b."""
    delta = (b[0] - a[0], b[1] - a[1])
    if delta not in DELTAS:
        raise ValueError(f"cells {a} and {b} are not 4-adjacent")
    return ACTIONS[DELTAS.index(delta)]


def as_cell(value: Any, label: str) -> Cell:
    """The (row, col) pair of ints in ``value``, or ValueError naming ``label``: one check for every caller."""
    # Any: value is whatever a caller or a map file gave (a tuple, a list, an array row); checked here
    try:
        r, c = value
        if int(r) != r or int(c) != c:
            raise ValueError
        return (int(r), int(c))
    except (TypeError, ValueError):
        raise ValueError(f"{label} must be a (row, col) pair of integers, got {value!r}") from None


def _is_comment(line: str) -> bool:
    return line == "#" or line.startswith("# ") or line.startswith("#\t")


def parse_map(text: str, name: str = "map") -> World:
    """Parse a map in the format described in this module's docstring.

    Raises MapError (a ValueError) naming the line and column of the first problem:
    ragged rows, unknown characters, a missing or repeated S or G, no grid at all, or
    a goal that cannot be reached from the start.
    """
    lines = text.splitlines()
    first = 0
    while first < len(lines) and (not lines[first].strip() or _is_comment(lines[first].rstrip())):
        first += 1
    if first == len(lines):
        raise MapError(name, len(lines) + 1, 1, "no grid rows found (only comments or blank lines)")
    grid: list[str] = []
    for ln in range(first, len(lines)):
        row = lines[ln].rstrip()
        if not row:
            break
        grid.append(row)
    # Anything after the blank line that ended the grid must itself be blank.
    for ln in range(first + len(grid), len(lines)):
        if lines[ln].strip():
            raise MapError(name, ln + 1, 1, "text after the blank line that ended the grid")

    width = len(grid[0])
    start: Cell | None = None
    goal: Cell | None = None
    blocked = np.zeros((len(grid), width), dtype=np.bool_)
    for r, row in enumerate(grid):
        line_no = first + r + 1
        for c, ch in enumerate(row):
            if ch not in _GRID_CHARS:
                raise MapError(name, line_no, c + 1, f"unknown character {ch!r} (expected one of # . S G)")
        if len(row) != width:
            raise MapError(
                name,
                line_no,
                min(len(row), width) + 1,
                f"ragged row: {len(row)} cell{'s' if len(row) != 1 else ''}, but the first grid row (line {first + 1}) has {width}",
            )
        for c, ch in enumerate(row):
            if ch == "#":
                blocked[r, c] = True
            elif ch in "SG":
                seen = start if ch == "S" else goal
                if seen is not None:
                    raise MapError(
                        name,
                        line_no,
                        c + 1,
                        f"second {ch!r}: already at line {first + seen[0] + 1}, column {seen[1] + 1}",
                    )
                if ch == "S":
                    start = (r, c)
                else:
                    goal = (r, c)
    last = first + len(grid)
    if start is None:
        raise MapError(name, last, 1, f"no start 'S' in the grid (lines {first + 1}-{last})")
    if goal is None:
        raise MapError(name, last, 1, f"no goal 'G' in the grid (lines {first + 1}-{last})")
    world = World(name=name, blocked=blocked, start=start, goal=goal, text=text)
    if world.distances_to(goal)[start] == np.inf:
        raise MapError(
            name,
            first + goal[0] + 1,
            goal[1] + 1,
            f"goal at cell{goal} cannot be reached from the start at cell{start}",
        )
    return world


def shipped_worlds() -> list[str]:
    """Names of the maps shipped as package data (``qubot_fleet/data/worlds/*.txt``)."""
    folder = resources.files("qubot_fleet").joinpath("data", "worlds")
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".txt"))


def load_world(name_or_path: str | Path) -> World:
    """Load a shipped map by name (e.g. ``"rooms_with_corridor"``) or a map file by path.

    A value that names an existing file is read as a path; otherwise it must be a
    shipped name.  Errors say which names exist.
    """
    path = Path(name_or_path)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"cannot read map file {str(path)!r}: {exc}") from None
        return parse_map(text, name=path.stem)
    name = str(name_or_path)
    if name in shipped_worlds():
        resource = resources.files("qubot_fleet").joinpath("data", "worlds", f"{name}.txt")
        return parse_map(resource.read_text(encoding="utf-8"), name=name)
    raise ValueError(f"no map file {name!r} and no shipped world of that name; shipped: {', '.join(shipped_worlds())}")
