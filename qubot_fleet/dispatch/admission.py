"""What the mainframe refuses at submit: a task that cannot run, said within one round trip.

Why at submit and not in the auction: a goal off the map, a pinned qubot that is not there,
or a peer that is the task's own qubot would otherwise be queued, auctioned and declined for
seconds (or for ever) before anyone hears of it. The mainframe has what it needs to know
now: the fleet's maps (the worlds the qubots announce in their QubotState, and `--map`) and
who is alive. Pure functions over those, so the dispatcher's rules stay testable without a
network; the node turns a `Refusal` into an error reply.

A fleet whose qubots are on different maps is checked against the maps of the qubots that
could be assigned (the pinned one, else every alive one): the task is refused only when
none of them can take it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from qubot_fleet.contract.messages import TaskRecord, TaskRequest
from qubot_fleet.tasks.params import LearnParams, NavigateParams, PeerParams, SurveyParams, TaskParams
from qubot_fleet.world.grid import Cell, World

__all__ = ["Refusal", "map_problem", "refusal", "same_body"]


@dataclass(frozen=True)
class Refusal:
    """Why a TaskRequest is not queued: `code` for programs, `text` for people."""

    code: str
    text: str


def same_body(req: TaskRequest, rec: TaskRecord) -> bool:
    """Whether a repeated request id asks for the same task (kind, params, priority, pin)."""
    return (req.kind, req.params, req.priority, req.qubot) == (rec.kind, rec.params, rec.priority, rec.pinned)


def _cell_problem(world: World, cell: Cell, what: str) -> str | None:
    r, c = cell
    if not (0 <= r < world.rows and 0 <= c < world.cols):
        return f"{what} {list(cell)} is off the {world.rows}x{world.cols} map {world.name!r}"
    if not world.is_free(cell):
        return f"{what} {list(cell)} is a wall on map {world.name!r}"
    return None


def _reachable(world: World, frm: Cell, to: Cell) -> bool:
    return bool(np.isfinite(world.distances_to(to)[frm]))


def map_problem(params: TaskParams, world: World, at: Iterable[Cell] = ()) -> str | None:
    """Why `params` cannot run on `world` (None when they can). `at`: where the qubots on
    this map are, when known; a goal none of them can reach is a problem too."""
    cells = [c for c in at if world.is_free(c)]
    if isinstance(params, NavigateParams):
        problem = _cell_problem(world, params.goal, "goal")
        if problem is None and cells and not any(_reachable(world, c, params.goal) for c in cells):
            problem = f"goal {list(params.goal)} cannot be reached on map {world.name!r}"
        return problem
    if isinstance(params, LearnParams):
        start = world.start if params.start is None else params.start
        goal = world.goal if params.goal is None else params.goal
        problem = _cell_problem(world, start, "start") or _cell_problem(world, goal, "goal")
        if problem is None and not _reachable(world, start, goal):
            problem = f"goal {list(goal)} cannot be reached from start {list(start)} on map {world.name!r}"
        return problem
    if isinstance(params, SurveyParams) and not any(world.is_free(c) for c in params.cells):
        return f"no cell of the survey is on a free cell of map {world.name!r} (all off the map or walls)"
    return None


def refusal(
    req: TaskRequest,
    alive: set[str],
    worlds: Mapping[str, World | None],
    cells: Mapping[str, Cell],
    default_world: World | None = None,
) -> Refusal | None:
    """Why the mainframe refuses `req` now (None to queue it).

    alive: the qubots whose liveliness token is up; worlds: each qubot's announced map (None
    when it announced none or one the mainframe cannot load); cells: where they are;
    default_world: `mainframe --map`, used for the qubots whose map is unknown."""
    params = req.params
    peer = params.peer if isinstance(params, PeerParams) else None
    if peer is not None and peer == req.qubot:
        return Refusal("peer-is-pinned", f"the peer {peer} is the qubot the task is pinned to; name another qubot")
    if req.qubot is not None and req.qubot not in alive:
        return Refusal("qubot-not-alive", f"qubot {req.qubot} is not alive (alive: {_names(alive)})")
    if peer is not None and peer not in alive:
        return Refusal("peer-not-alive", f"peer {peer} is not alive (alive: {_names(alive)})")
    candidates = [req.qubot] if req.qubot is not None else sorted(alive - {peer} if peer else alive)
    by_map: dict[str, tuple[World, list[Cell]]] = {}
    for q in candidates:
        world = worlds.get(q) or default_world
        if world is not None:
            entry = by_map.setdefault(world.name, (world, []))
            if q in cells:
                entry[1].append(cells[q])
    if not by_map and default_world is not None:
        by_map[default_world.name] = (default_world, [])
    problems = [map_problem(params, w, at) for w, at in by_map.values()]
    if problems and all(p is not None for p in problems):
        return Refusal("cannot-run", "; ".join(sorted({p for p in problems if p is not None})))
    return None


def _names(alive: set[str]) -> str:
    return ", ".join(sorted(alive)) or "none"
