"""One owner per formula, state set and key: the rule read from the source, so it holds
after whoever wrote it.

Every module of qubot_fleet is parsed with `ast` (docstrings and comments do not count,
code does wherever it stands): a second definition of a Wilson interval, a t quantile,
a Clopper-Pearson interval or a bootstrap outside `stats/`, of the cooperative merge
outside `learning/cooperation.py`, a literal tuple or set of task states outside the
contract's messages, a hand-spelled `qf/...` key outside `contract/keys.py`, or a bench
reading MCAP with the bare `mcap` reader fails here with the file and line.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from qubot_fleet.contract.messages import TASK_STATES

PACKAGE = Path(__file__).resolve().parent.parent / "qubot_fleet"

# function names (a regex over the def's name) -> the one module allowed to define them
OWNED_DEFS: dict[str, str] = {
    r"wilson\w*": "stats/intervals.py",
    r"clopper\w*|_?beta_ppf|beta_quantile": "stats/distributions.py|stats/intervals.py",
    r"_?t95|t_quantile|_?t975|student_t\w*|betainc|_betacf|t_halfwidth|_?normal_quantile": (
        "stats/distributions.py|stats/intervals.py"
    ),
    r"\w*bootstrap\w*|median_interval": "stats/bootstrap.py",
    r"merge_tables|merge_stack|tables_of": "learning/cooperation.py",
}
# a t table in any spelling: its first entries
T_TABLE = re.compile(r"12\.706|4\.303")
KEY_OWNER = "contract/keys.py"
# the contract's published key table (text for docs/contract.md, rows like `qf/<fleet>/qubot/<id>`)
KEY_TABLE = "contract/schemas.py"
STATES_OWNER = "contract/messages.py"
MCAP_YARDSTICK = "bench/replay.py"  # the bare `mcap` loop is what that bench measures ours against


def _modules() -> Iterator[tuple[str, ast.Module, str]]:
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        yield path.relative_to(PACKAGE).as_posix(), ast.parse(text, filename=str(path)), text


def _docstrings(tree: ast.Module) -> set[int]:
    """ids of the string constants that are docstrings (they may quote anything)."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def _owned(rel: str, owners: str) -> bool:
    return rel in owners.split("|")


def test_each_formula_is_defined_once() -> None:
    found: list[str] = []
    for rel, tree, text in _modules():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for pattern, owners in OWNED_DEFS.items():
                    if re.fullmatch(pattern, node.name) and not _owned(rel, owners):
                        found.append(f"{rel}:{node.lineno}: def {node.name} (owned by {owners})")
        if not rel.startswith("stats/"):
            for i, line in enumerate(text.splitlines(), 1):
                if T_TABLE.search(line.split("#")[0]):
                    found.append(f"{rel}:{i}: a t table (stats.t_quantile is exact)")
    assert not found, "\n".join(found)


def test_the_owners_define_what_they_own() -> None:
    from qubot_fleet import stats
    from qubot_fleet.learning import cooperation

    for name in ("wilson", "clopper_pearson", "t_quantile", "t_halfwidth", "bootstrap_ci", "bootstrap_mean"):
        assert callable(getattr(stats, name)), name
    assert callable(cooperation.merge_tables) and callable(cooperation.merge_stack)


def _state_set(node: ast.AST) -> bool:
    if not isinstance(node, (ast.Tuple, ast.Set, ast.List)) or len(node.elts) < 2:
        return False
    return all(isinstance(e, ast.Constant) and e.value in TASK_STATES for e in node.elts)


def test_task_state_sets_are_named_in_the_contract() -> None:
    found = [
        f"{rel}:{node.lineno}: {ast.unparse(node)}"
        for rel, tree, _ in _modules()
        if rel != STATES_OWNER
        for node in ast.walk(tree)
        if _state_set(node)
    ]
    assert not found, "state sets belong in contract/messages.py:\n" + "\n".join(found)


def _strings(tree: ast.Module) -> Iterator[tuple[int, str]]:
    """Every string literal's text (an f-string: its literal head), docstrings left out."""
    skip = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
            yield node.lineno, str(node.values[0].value)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip:
            yield node.lineno, node.value


def test_key_expressions_come_from_contract_keys() -> None:
    found = [
        f"{rel}:{line}: {text[:60]!r}"
        for rel, tree, _ in _modules()
        if rel not in (KEY_OWNER, KEY_TABLE)
        for line, text in _strings(tree)
        if text.startswith("qf/")
    ]
    assert not found, "spell keys with contract.keys (Keys, fleet_key, with_fleet):\n" + "\n".join(found)


def test_benches_read_mcap_through_the_recording_reader() -> None:
    found = []
    for rel, tree, _ in _modules():
        if not rel.startswith("bench/") or rel == MCAP_YARDSTICK:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "mcap.reader":
                found.append(f"{rel}:{node.lineno}: from mcap.reader import ...")
    assert not found, "read recordings with qubot_fleet.recording.reader:\n" + "\n".join(found)


@pytest.mark.parametrize(
    ("source", "rule"),
    [
        ("def wilson(k, n):\n    return 0, 1\n", test_each_formula_is_defined_once),
        ("X = ('assigned', 'underway')\n", test_task_state_sets_are_named_in_the_contract),
        ("K = f'qf/{fleet}/qubot/x'\n", test_key_expressions_come_from_contract_keys),
    ],
)
def test_each_rule_catches_a_second_copy(source: str, rule: object, tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "copy.py").write_text(source)
    monkeypatch.setitem(globals(), "PACKAGE", tmp_path)
    with pytest.raises(AssertionError):
        rule()  # type: ignore[operator]


# the names the old progress shapes went by; every long-running core now takes `progress: Progress`
OLD_PROGRESS_NAMES = frozenset({"on_progress", "on_status"})
PROGRESS_USERS = ("learning/", "experiments/", "bench/")


def test_long_work_reports_through_the_one_progress_protocol() -> None:
    found = []
    for rel, tree, _ in _modules():
        if not rel.startswith(PROGRESS_USERS):
            continue
        for node in ast.walk(tree):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) or node.name.startswith("_"):
                continue
            for arg in [*node.args.args, *node.args.kwonlyargs]:
                note = ast.unparse(arg.annotation) if arg.annotation is not None else ""
                if arg.arg in OLD_PROGRESS_NAMES or (arg.arg == "progress" and "Progress" not in note):
                    found.append(f"{rel}:{node.lineno}: {node.name}({arg.arg}: {note})")
    assert not found, "take `progress: Progress | None` (qubot_fleet.progress):\n" + "\n".join(found)
