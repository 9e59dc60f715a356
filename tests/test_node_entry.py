"""Each node process boots as `python -m qubot_fleet.nodes.<x>` with its own flags, and
refuses a bad option in one line with exit code 2, before it opens any session."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# module -> (a flag its --help lists, argv its options model or parser refuses, words of the refusal)
NODES = {
    "qubot_fleet.nodes.qubot": ("--rate", ["--id", "q01", "--rate", "5000"], "--rate"),
    "qubot_fleet.nodes.mainframe": ("--max-attempts", ["--split-size", "100"], "--split-size"),
    "qubot_fleet.nodes.qnet": ("--eavesdrop", ["--eavesdrop", "q01"], "--eavesdrop"),
    "qubot_fleet.nodes.router": ("--listen", ["--mode", "no-such-mode"], "--mode"),
    "qubot_fleet.nodes.recorder": ("--split-size", ["--fleet", "Bad/Fleet"], "fleet"),
}


def _run(module: str, *argv: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", module, *argv], capture_output=True, text=True, timeout=60, cwd=ROOT, env=env
    )


@pytest.mark.parametrize("module", sorted(NODES))
def test_a_node_module_is_a_program_with_its_own_help(module: str) -> None:
    flag, _, _ = NODES[module]
    res = _run(module, "--help")
    assert res.returncode == 0, res.stderr
    assert flag in res.stdout and "--log-level" in res.stdout


@pytest.mark.parametrize("module", sorted(NODES))
def test_a_bad_option_is_one_line_and_exit_2(module: str) -> None:
    _, argv, words = NODES[module]
    res = _run(module, *argv)
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and "error" in lines[0] and words in lines[0], res.stderr


def test_the_cli_command_shares_the_node_s_flags() -> None:
    """`qubot-fleet qubot` and `python -m qubot_fleet.nodes.qubot` list the same options."""
    from qubot_fleet.cli import build_parser
    from qubot_fleet.nodes import qubot
    from qubot_fleet.nodes.entry import OneLineParser

    cli = build_parser(["qubot"])
    sub = cli._subparsers._group_actions[0].choices["qubot"]  # type: ignore[union-attr]
    own = OneLineParser(prog="qubot")
    qubot.add_arguments(own)
    flags = {s for a in own._actions for s in a.option_strings}
    assert flags and flags <= {s for a in sub._actions for s in a.option_strings}


def test_the_options_models_check_their_own_ranges() -> None:
    from pydantic import ValidationError

    from qubot_fleet.nodes.mainframe.options import MainframeOptions
    from qubot_fleet.nodes.qnet import QnetConfig
    from qubot_fleet.nodes.qubot_config import QubotConfig

    assert QubotConfig(qubot_id="q01", rate_hz=1000).rate_hz == 1000
    for bad in ({"rate_hz": 0.01}, {"seed": -1}, {"depolarizing": 1.5}, {"anomalies": -2}, {"qubot_id": "Q 1"}):
        with pytest.raises(ValidationError):
            QubotConfig(**{"qubot_id": "q01", **bad})
    assert QnetConfig(eavesdrop="q01,q02").eavesdrop == ("q01", "q02")
    with pytest.raises(ValidationError):
        QnetConfig(eavesdrop="q01,q01")
    with pytest.raises(ValidationError):
        MainframeOptions(db="/no/such/folder/fleet.db")


def test_booting_a_node_never_imports_the_command_tree() -> None:
    """A node's module and everything it imports stay clear of `qubot_fleet.cli` (a launch
    runs the module itself), and a launch's plan runs the node modules."""
    from qubot_fleet.ops.fleet_plan import FleetPlan, plan_processes
    from qubot_fleet.world.grid import load_world

    modules = [
        f"{m}.process" if m.endswith("mainframe") else f"{m}.node" if m.endswith("recorder") else m for m in NODES
    ]
    code = (
        "import importlib, sys\n"
        f"for name in {sorted(modules)!r}:\n"
        "    importlib.import_module(name)\n"
        "print(sorted(m for m in sys.modules if m.startswith('qubot_fleet.cli')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout
    specs = plan_processes(FleetPlan(qubots=2), load_world("rooms_with_corridor"))
    assert {s.module for s in specs} == {f"qubot_fleet.nodes.{x}" for x in ("router", "mainframe", "qnet", "qubot")}
