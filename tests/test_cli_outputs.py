"""One output-file rule for every command that writes a file a user names: a file that
exists is refused in one line, before any work, unless --force; with --force it is
replaced."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from conftest import run_cli

# (command line with {out} for the existing file): each would run for seconds to minutes
# (or open a zenoh session) if the check came after the work
COMMANDS = [
    ["experiment", "grover-table", "--out", "{out}"],
    ["experiment", "grover-table", "--plot", "{out}"],
    ["experiment", "chsh", "--plot", "{out}"],
    ["experiment", "qkd", "--plot", "{out}"],
    ["experiment", "noise", "--plot", "{out}"],
    ["experiment", "patrol", "--csv", "{out}"],
    ["experiment", "grover-navigate", "--plot", "{out}"],
    ["replay", "plot", "no-such.mcap", "-o", "{out}"],
    ["replay", "recover", "no-such.mcap", "{out}"],
    ["record", "--out", "{out}"],
]


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: " ".join(a[:2]) + " " + a[-2])
def test_an_existing_output_is_refused_in_one_line_before_any_work(tmp_path: Path, argv: list[str]) -> None:
    out = tmp_path / "mine.out"
    out.write_text("a user's file\n")
    t0 = time.monotonic()
    run = run_cli(*(a.replace("{out}", str(out)) for a in argv))
    took = time.monotonic() - t0
    assert run.returncode == 2 and run.stdout == "", (run.returncode, run.stdout, run.stderr)
    assert run.stderr.count("\n") == 1 and f"{out} exists" in run.stderr and "--force" in run.stderr, run.stderr
    assert out.read_text() == "a user's file\n"
    assert took < 5, f"{took:.1f} s: work was done before the check"


def test_force_replaces_the_file(tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    out.write_text("a user's file\n")
    run = run_cli("experiment", "grover-table", "--actions", "100", "--trials", "5", "--out", str(out), "--force")
    assert run.returncode == 0, run.stderr
    assert out.read_text().startswith("actions,")


def test_grover_table_writes_no_file_unasked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    run = run_cli("experiment", "grover-table", "--actions", "100", "--trials", "5")
    assert run.returncode == 0, run.stderr
    assert list(tmp_path.iterdir()) == []


def test_every_option_of_every_command_says_what_it_does() -> None:
    """`experiment qkd --help` listed --qbers and --sizes with no text."""
    import argparse

    from qubot_fleet.cli import build_parser

    silent: list[str] = []

    def walk(parser: argparse.ArgumentParser, path: list[str]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*path, name])
            elif action.option_strings and not action.help:
                silent.append(f"{' '.join(path)} {action.option_strings[0]}")

    walk(build_parser(), [])
    assert silent == []
