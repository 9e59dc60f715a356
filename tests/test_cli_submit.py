"""`task submit`'s options are generated from the task params models: every field is an
option whose help shows its meaning and default, the README's commands still parse to
the tasks they always made, and a bad value is one line (no mainframe needed)."""

from __future__ import annotations

import re
import shlex
from typing import Any

import pytest
from conftest import run_cli

from qubot_fleet.cli import build_parser
from qubot_fleet.cli.commands.task.submit import build_request
from qubot_fleet.contract.messages import TaskRequest
from qubot_fleet.contract.tasks import PARAMS_BY_KIND
from qubot_fleet.tasks.params import LearnParams, NavigateParams, QkdParams, SurveyParams, TeleportParams


def help_of(*argv: str) -> str:
    out = run_cli("task", "submit", *argv, "--help")
    assert out.returncode == 0, out.stderr
    return re.sub(r"\s+", " ", out.stdout)  # argparse wraps help lines


def shown_default(field: Any) -> str | None:
    """The default as the help must show it, from the field itself."""
    if field.is_required():
        return "required"
    value = field.get_default(call_default_factory=True)
    if value is None:
        return field.json_schema_extra["unset"]
    if isinstance(value, tuple):
        return " ".join(map(str, value))
    return str(value)


@pytest.mark.parametrize("kind", list(PARAMS_BY_KIND))
def test_every_field_is_an_option_with_its_meaning_and_default(kind: str) -> None:
    model = PARAMS_BY_KIND[kind]
    assert model.model_fields, kind
    own, overview = help_of(kind), help_of()
    for name, field in model.model_fields.items():
        flag = "--" + name.replace("_", "-")
        assert field.description, f"{kind}.{name} has no description"
        for text in (own, overview):
            assert flag in text and field.description in text, (kind, name)
            assert re.search(re.escape(field.description) + r" \([^)]*" + re.escape(shown_default(field)), text), (
                f"{kind} {flag}: default {shown_default(field)!r} not shown"
            )
    assert "(default: 5)" in own and "pin the task to this qubot" in own  # TaskRequest's own fields


def parsed(command: str) -> TaskRequest:
    argv = shlex.split(command)[1:]  # without `qubot-fleet`
    return build_request(build_parser().parse_args(argv))


@pytest.mark.parametrize(
    "command, params, extra",
    [
        ("qubot-fleet task submit navigate --goal 8,8 --wait", NavigateParams(goal=(8, 8)), {}),
        (
            "qubot-fleet task submit learn --algorithm qrl --episodes 300 --alpha 0.2 --wait",
            LearnParams(algorithm="qrl", episodes=300, alpha=0.2),
            {},
        ),
        (
            "qubot-fleet task submit survey --cells '0,12;1,12;2,12;3,12' --sensor squid",
            SurveyParams(cells=((0, 12), (1, 12), (2, 12), (3, 12)), sensor="squid"),
            {},
        ),
        (
            "qubot-fleet task submit qkd --qubot q01 --peer q02 --wait",
            QkdParams(peer="q02"),
            {"qubot": "q01"},
        ),
        (
            "qubot-fleet task submit teleport --peer q02 --state 0.6 0.8j --priority 7",
            TeleportParams(peer="q02", state=((0.6, 0.0), (0.0, 0.8))),
            {"priority": 7},
        ),
    ],
)
def test_the_readme_commands_make_the_same_tasks(command: str, params: Any, extra: dict[str, Any]) -> None:
    req = parsed(command)
    assert req.params == params
    assert (req.priority, req.qubot) == (extra.get("priority", 5), extra.get("qubot"))
    assert req.request_id.startswith("cli-")


def test_an_option_not_given_takes_the_model_default() -> None:
    req = parsed("qubot-fleet task submit learn")
    assert req.params == LearnParams() and req.params.episodes == LearnParams.model_fields["episodes"].default


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["learn", "--alpha", "1.5"], "params.alpha"),
        (["learn", "--algorithm", "dqn"], "--algorithm"),
        (["survey", "--cells", "0,12;x"], "--cells"),
        (["superdense", "--peer", "q02", "--messages", "4"], "params.messages"),
        (["qkd", "--peer", "Q 2"], "params.peer"),
        (["navigate"], "--goal"),
    ],
)
def test_bad_values_are_one_line(argv: list[str], needle: str) -> None:
    out = run_cli("task", "submit", *argv, "-e", "tcp/127.0.0.1:1")
    assert out.returncode == 2 and out.stdout == "", out
    assert out.stderr.count("\n") == 1 and needle in out.stderr, out.stderr
