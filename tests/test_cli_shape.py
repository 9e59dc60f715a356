"""The shape the house asks of the command line (docs/architecture.md, STYLE.md):

- a command module parses its flags, calls one function elsewhere and prints: none is
  longer than LIMIT lines;
- every table and progress display goes through `qubot_fleet/cli/ui.py`: no other module
  lays out columns by hand (`f"{x:>7}"`, `.ljust()`), draws a live `\\r` line, or asks
  whether a stream is a terminal.

A source scan (tokenize, so comments and docstrings that show such code do not count).
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "qubot_fleet"
COMMANDS = PACKAGE / "cli" / "commands"
UI = PACKAGE / "cli" / "ui.py"
LIMIT = 100

# Modules another piece of work is rewriting right now; each entry must still break the
# rule it is excused from (checked below), so the list can only shrink.
REWRITTEN_ELSEWHERE: dict[str, str] = {}

_ALIGNED_FIELD = re.compile(r"\{[^{}]*:[^{}]*[<>^](\d|\{)")  # {x:>7}, {x:<{width}}
_CARRIAGE_RETURN = re.compile(r"(?<!\\)(?:\\\\)*\\r")  # the escape \r, not a shown "\\r"
_JUSTIFY = {"ljust", "rjust", "center"}


def _rel(path: Path) -> str:
    return path.relative_to(PACKAGE).as_posix() if path.is_relative_to(PACKAGE) else str(path)


def _command_modules() -> list[Path]:
    return sorted(p for p in COMMANDS.rglob("*.py") if "COMMAND = (" in p.read_text(encoding="utf-8"))


def _terminal_code(path: Path) -> list[str]:
    """What in `path` lays out a table or a progress line by hand, one entry per find."""
    found = []
    tokens = list(tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline))
    for i, tok in enumerate(tokens):
        where = f"{_rel(path)}:{tok.start[0]}"
        if tok.type == tokenize.STRING:
            prefix = tok.string[: len(tok.string) - len(tok.string.lstrip("rRbBuUfF"))].lower()
            if "b" not in prefix and _CARRIAGE_RETURN.search(tok.string):
                found.append(f"{where}: a live \\r line")
            if "f" in prefix and _ALIGNED_FIELD.search(tok.string):
                found.append(f"{where}: an aligned f-string field")
        elif tok.type == tokenize.NAME and i and tokens[i - 1].string == ".":
            if tok.string in _JUSTIFY:
                found.append(f"{where}: .{tok.string}()")
            elif tok.string == "isatty":
                found.append(f"{where}: isatty(): the UI decides what a terminal gets")
    return found


def test_the_scan_finds_hand_laid_tables_and_live_lines(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text(
        'import sys\nprint(f"{name:<{w}}  {count:>7}")\nprint(h.ljust(9))\nsys.stderr.write("\\r" + line)\n'
        "tty = sys.stdout.isatty()\n"
        'MAGIC = b"\\x89MCAP0\\r\\n"\nprint(f"{x:.2f} {y!r}")\n"""a docstring showing f"{x:>7}", .ljust() and `\\\\r`"""\n'
    )
    found = _terminal_code(bad)
    assert [f.split(": ", 1)[1] for f in found] == [
        "an aligned f-string field",
        ".ljust()",
        "a live \\r line",
        "isatty(): the UI decides what a terminal gets",
    ]


def test_no_module_but_the_ui_lays_out_tables_or_progress_by_hand() -> None:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path != UI and _rel(path) not in REWRITTEN_ELSEWHERE:
            found += _terminal_code(path)
    assert not found, "print tables and progress through qubot_fleet.cli.ui:\n" + "\n".join(found)


@pytest.mark.parametrize("path", _command_modules(), ids=_rel)
def test_a_command_module_is_short(path: Path) -> None:
    lines = len(path.read_text(encoding="utf-8").splitlines())
    if _rel(path) in REWRITTEN_ELSEWHERE:
        pytest.skip(REWRITTEN_ELSEWHERE[_rel(path)])
    assert lines <= LIMIT, f"{_rel(path)}: {lines} lines; a command parses, calls one function elsewhere, prints"


def test_the_excused_modules_still_need_their_excuse() -> None:
    for rel in REWRITTEN_ELSEWHERE:
        path = PACKAGE / rel
        long = path.is_relative_to(COMMANDS) and len(path.read_text(encoding="utf-8").splitlines()) > LIMIT
        assert long or _terminal_code(path), f"{rel} follows the rules now: take it off REWRITTEN_ELSEWHERE"
