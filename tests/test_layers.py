"""The package's layers, read from its source: who may import whom, no import cycle, and
no zenoh below the mesh.

Why from the source and not from a running interpreter: an import inside a function runs
only when that function does, and a layer is broken the day such an import is written,
not the day it first runs. So every module of qubot_fleet is parsed with `ast`, and every
import statement counts wherever it stands (module level, function, method, `try`),
as do `importlib.import_module("...")` / `__import__("...")` calls with a literal name.

LAYERS is the table docs/architecture.md shows: a new top-level package fails this test
until it has a row, so the table cannot fall behind the tree.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "qubot_fleet"

_ALL = frozenset(
    {
        "stats",
        "progress",
        "world",
        "quantum",
        "learning",
        "tasks",
        "traffic",
        "robot",
        "contract",
        "mesh",
        "ros2",
        "recording",
        "nodes",
        "deployment",
        "ops",
    }
    | {"dispatch", "experiments", "bench", "cli"}
)

# Which other top-level packages each one may import (itself always; the root package
# `qubot_fleet/__init__.py` holds only __version__ and may be imported by anyone).
LAYERS: dict[str, frozenset[str]] = {
    # Intervals, exact quantiles, the one bootstrap, significance tests: numpy only, the
    # bottom row, since the robot's survey threshold needs the t quantile as much as the
    # experiments and benches need the intervals.
    "stats": frozenset(),
    # The one progress-callback shape (a Protocol, standard library only): the learners,
    # the experiments and the benches report through it, the CLI's bar implements it.
    "progress": frozenset(),
    # The grid world, its dynamics, the magnetic field, the rewards: numpy only, the
    # ground the learners, the robot, the recorder's map and the manifests stand on.
    "world": frozenset(),
    # The simulator core (state, gates, Grover, search, protocols, the qnet channel):
    # numpy only, so it can be tested, benchmarked and checked against the paper alone.
    "quantum": frozenset(),
    # Learners run on the world's dynamics; QRL-Grover amplifies with quantum's rotation.
    "learning": frozenset({"progress", "quantum", "world"}),
    # The paper's hardware (Fig. 1) is made of quantum parts, acts in the world, and its
    # learn task runs the learners. It never talks to the wire: the node does that.
    # Task kinds and their parameter models (pydantic): below both robot (executors receive
    # them) and contract (which carries them); the algorithm names come from learning.
    "tasks": frozenset({"learning"}),
    # Traffic rules and multi-agent planners: cells and searches, so the world and the
    # quantum search only; the robot, the mainframe and the replay checker share them.
    "traffic": frozenset({"quantum", "world"}),
    "robot": frozenset({"stats", "quantum", "world", "learning", "tasks", "traffic"}),
    # The wire contract (messages, keys, codec, schemas): pydantic only, so every process
    # and every offline reader shares it without pulling in the simulation.
    "contract": frozenset({"tasks"}),
    # ROS 2's view of the contract's messages (rmw_zenoh's graph, CDR by rosbags): pure,
    # below the mesh (`mesh echo`), the recording (rosbag2 export) and the nodes.
    "ros2": frozenset({"contract"}),
    # zenoh sessions and query/reply, speaking the contract's codec (and reading ROS 2's).
    "mesh": frozenset({"contract", "ros2"}),
    # MCAP of the contract's messages, written and read offline; draws the world's map.
    "recording": frozenset({"contract", "world", "traffic", "ros2"}),
    # The mainframe's rules (task lifecycle, auctions, deadlines, the link-down rule): a
    # pure state machine fed events with `now`, answering actions. The contract's records
    # and task models, and the world for what cannot run at submit; never the wire.
    "dispatch": frozenset({"contract", "tasks", "world"}),
    # A multi-host fleet's files (manifest, security configs, certificates, units): ids
    # checked by the contract, maps read by the world; files only, no process, no session.
    "deployment": frozenset({"contract", "world"}),
    # The processes compose every layer below them. Not ops (ops starts nodes as
    # subprocesses by module name, never the other way) and nothing above.
    "nodes": frozenset(
        {
            "stats",
            "world",
            "quantum",
            "learning",
            "tasks",
            "traffic",
            "robot",
            "contract",
            "mesh",
            "ros2",
            "recording",
            "dispatch",
        }
    ),
    # The supervisor, fleet plans and the lab's clients: it starts nodes by module name (no
    # import), reads world maps and manifests, checks ids with the contract, and the lab
    # asks the mesh.
    # quantum: a launch checks --noise before start; ros2: and --ros2
    "ops": frozenset({"contract", "mesh", "world", "quantum", "ros2", "deployment"}),
    # Studies may run anything a user could, but are not driven by the benches or the CLI.
    "experiments": _ALL - {"cli", "bench"},
    # Benchmarks measure every layer, experiments included; only the CLI sits above them.
    "bench": _ALL - {"cli"},
    # The `qubot-fleet` command is the top: it may import everything.
    "cli": _ALL,
}

# Packages whose code is pure computation or data: none of it may open a zenoh session.
NO_ZENOH = frozenset(
    {
        "stats",
        "progress",
        "quantum",
        "world",
        "learning",
        "traffic",
        "robot",
        "contract",
        "ros2",
        "recording",
        "dispatch",
        "deployment",
    }
)

_ROOT_MODULES = {"qubot_fleet": frozenset(), "qubot_fleet.__main__": frozenset({"cli"})}


@dataclass(frozen=True)
class Import:
    source: str  # importing module
    target: str  # imported module, as written (resolved for relative imports)
    line: int
    type_only: bool  # under `if TYPE_CHECKING:`: a dependency, but nothing runs


def modules(root: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is a package's __init__) for every module under ``root``."""
    out: dict[str, tuple[Path, bool]] = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports(name: str, path: Path, is_pkg: bool, known: Mapping[str, object]) -> Iterator[Import]:
    """Every import in one module, wherever it stands."""

    def walk(node: ast.AST, type_only: bool) -> Iterator[Import]:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.body:
                yield from walk(child, True)
            for child in node.orelse:
                yield from walk(child, type_only)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(name, alias.name, node.lineno, type_only)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                yield Import(name, sub if sub in known else module, node.lineno, type_only)
        elif (
            isinstance(node, ast.Call)
            and (
                (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                or (isinstance(node.func, ast.Name) and node.func.id in ("__import__", "import_module"))
            )
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            yield Import(name, node.args[0].value, node.lineno, type_only)
        for child in ast.iter_child_nodes(node):
            yield from walk(child, type_only)

    yield from walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), False)


def scan(root: Path) -> tuple[dict[str, tuple[Path, bool]], list[Import]]:
    mods = modules(root)
    found = [imp for name, (path, is_pkg) in mods.items() for imp in imports(name, path, is_pkg, mods)]
    return mods, found


def layer(module: str) -> str:
    """The top-level package of a dotted name: `qubot_fleet.robot.tasks.qkd` -> `robot`."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _inside(target: str, mods: Mapping[str, object]) -> str | None:
    """The package module an import names (the nearest one that exists), or None if outside."""
    if target.split(".")[0] != "qubot_fleet":
        return None
    while target not in mods and "." in target:
        target = target.rsplit(".", 1)[0]
    return target


def module_graph(mods: Mapping[str, tuple[Path, bool]], found: list[Import]) -> dict[str, set[str]]:
    """Module -> modules it makes Python import at run time.

    Importing `a.b.c` runs `a/__init__` and `a/b/__init__` first, so those are edges too,
    except the importer's own enclosing packages (they are already being imported).
    Imports under TYPE_CHECKING never run and make no edge.
    """
    graph: dict[str, set[str]] = {name: set() for name in mods}
    for imp in found:
        target = _inside(imp.target, mods)
        if target is None or imp.type_only:
            continue
        own = imp.source.split(".")
        enclosing = {".".join(own[:i]) for i in range(1, len(own) + (1 if mods[imp.source][1] else 0))}
        parts = target.split(".")
        for i in range(1, len(parts) + 1):
            step = ".".join(parts[:i])
            if step in mods and step not in enclosing and step != imp.source:
                graph[imp.source].add(step)
    return graph


def find_cycle(graph: Mapping[str, set[str]]) -> list[str] | None:
    """One import cycle as a path `[a, b, ..., a]`, or None: depth-first, three colours."""
    state: dict[str, int] = {}  # 1 on the current path, 2 finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            cycle = visit(start)
            if cycle:
                return cycle
    return None


def layer_violations(mods: Mapping[str, tuple[Path, bool]], found: list[Import]) -> list[str]:
    top = mods["qubot_fleet"][0].parent.parent
    bad = []
    for imp in found:
        target = _inside(imp.target, mods)
        if target is None:
            continue
        src, dst = layer(imp.source), layer(target)
        if imp.source in _ROOT_MODULES:
            allowed = _ROOT_MODULES[imp.source]
        else:
            allowed = LAYERS.get(src, frozenset())
        if dst == src or (target == "qubot_fleet" and imp.source != "qubot_fleet") or dst in allowed:
            continue
        bad.append(f"{mods[imp.source][0].relative_to(top)}:{imp.line}: {src or imp.source} -> {dst}")
    return bad


@pytest.fixture(scope="module")
def package() -> tuple[dict[str, tuple[Path, bool]], list[Import]]:
    return scan(PACKAGE)


# ---- the package ------------------------------------------------------------------------


def test_every_top_level_package_has_a_row(package: tuple[dict[str, tuple[Path, bool]], list[Import]]) -> None:
    mods, _ = package
    present = {layer(name) for name, (_, is_pkg) in mods.items() if is_pkg and name.count(".") == 1}
    assert present == set(LAYERS), (
        f"packages without a row: {present - set(LAYERS)}; rows without a package: {set(LAYERS) - present}"
    )
    stray = {name for name in mods if name.count(".") == 1 and not mods[name][1]} - set(_ROOT_MODULES)
    assert not stray, f"top-level modules outside every layer: {sorted(stray)}"


def test_imports_point_only_the_allowed_way(package: tuple[dict[str, tuple[Path, bool]], list[Import]]) -> None:
    bad = layer_violations(*package)
    assert not bad, "imports against the layer table:\n" + "\n".join(bad)


def test_no_import_cycle_between_modules(package: tuple[dict[str, tuple[Path, bool]], list[Import]]) -> None:
    cycle = find_cycle(module_graph(*package))
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_pure_layers_never_import_zenoh(package: tuple[dict[str, tuple[Path, bool]], list[Import]]) -> None:
    mods, found = package
    bad = [
        f"{mods[imp.source][0].relative_to(PACKAGE.parent)}:{imp.line}: {imp.target}"
        for imp in found
        if layer(imp.source) in NO_ZENOH and imp.target.split(".")[0] == "zenoh"
    ]
    assert not bad, "zenoh imported below the mesh:\n" + "\n".join(bad)


def test_no_module_getattr(package: tuple[dict[str, tuple[Path, bool]], list[Import]]) -> None:
    """A module `__getattr__` hides imports from this test (and from readers)."""
    mods, _ = package
    bad = [
        name
        for name, (path, _) in mods.items()
        for node in ast.parse(path.read_text(encoding="utf-8")).body
        if isinstance(node, ast.FunctionDef) and node.name in ("__getattr__", "__dir__")
    ]
    assert not bad, f"module __getattr__/__dir__ in {bad}"


# ---- the checker itself, on a small package written here ---------------------------------------


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "qubot_fleet"


def test_the_checker_sees_imports_in_functions_relative_imports_and_cycles(tmp_path: Path) -> None:
    root = _write(
        tmp_path,
        {
            "qubot_fleet/__init__.py": "",
            "qubot_fleet/world/__init__.py": "",
            "qubot_fleet/world/grid.py": "def f():\n    from ..robot import qcu\n    import zenoh\n",
            "qubot_fleet/robot/__init__.py": "",
            "qubot_fleet/robot/qcu.py": "from qubot_fleet.world import grid\n",
            "qubot_fleet/robot/bus.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import qcu\n",
            "qubot_fleet/robot/sensors.py": "import importlib\nm = importlib.import_module('qubot_fleet.world.grid')\n",
        },
    )
    mods, found = scan(root)
    seen = {(i.source, _inside(i.target, mods), i.type_only) for i in found}
    assert ("qubot_fleet.world.grid", "qubot_fleet.robot.qcu", False) in seen  # relative, in a function
    assert ("qubot_fleet.robot.bus", "qubot_fleet.robot.qcu", True) in seen
    assert ("qubot_fleet.robot.sensors", "qubot_fleet.world.grid", False) in seen
    assert any(i.target == "zenoh" and i.source == "qubot_fleet.world.grid" for i in found)
    graph = module_graph(mods, found)
    assert "qubot_fleet.robot" in graph["qubot_fleet.world.grid"]  # the package __init__ runs first
    assert "qubot_fleet.robot.qcu" not in graph["qubot_fleet.robot.bus"]  # type-only: no edge
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1]
    assert {"qubot_fleet.world.grid", "qubot_fleet.robot.qcu"} <= set(cycle)
    bad = [b for b in layer_violations(mods, found) if "world -> robot" in b]
    assert len(bad) == 1 and "world/grid.py:2" in bad[0]


def test_find_cycle_on_acyclic_and_cyclic_graphs() -> None:
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"b"}}) == ["b", "c", "b"]
    assert find_cycle({"a": {"a"}}) == ["a", "a"]
