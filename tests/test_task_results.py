"""Typed task results: a qubot's real result of every kind validates and round-trips, the
summaries read it, and a result that fails its model is bad input on the mainframe side
(counted, noted in one line, kept as sent), never a crash."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from comms_harness import Harness as CommsHarness
from test_dispatcher_rules import Harness, req
from test_robot_runtime import TINY, nav, run_to_end

from qubot_fleet.contract.tasks import TASK_KINDS, result_summary
from qubot_fleet.quantum.network import QuantumNetwork
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.runtime import QubotRuntime
from qubot_fleet.robot.tasks.qkd.alice import Bb84Responder, Qkd
from qubot_fleet.robot.tasks.superdense import Superdense, SuperdenseResponder
from qubot_fleet.robot.tasks.teleport import Teleport, TeleportResponder
from qubot_fleet.tasks.params import LearnParams, QkdParams, SuperdenseParams, SurveyParams, TeleportParams
from qubot_fleet.tasks.results import RESULTS_BY_KIND, BadResult, parse_result


def _runtime_results() -> dict[str, dict[str, Any]]:
    robot = Qubot(TINY, (0, 0), seed=4)
    rt = QubotRuntime("q01", robot)
    out = {}
    for task_id, kind, params in (
        ("l1", "learn", LearnParams(algorithm="qrl", episodes=40, alpha=0.1, seed=1)),
        ("n1", "navigate", nav(3, 4)),
        ("s1", "survey", SurveyParams(cells=((3, 4), (2, 4), (1, 4)))),
    ):
        assert rt.assign(task_id, params, 1).accepted
        last = run_to_end(rt, sleep=0.005)[-1]
        assert last.event == "completed", last.error
        out[kind] = last.result
    return out


def _comms_results() -> dict[str, dict[str, Any]]:
    out = {}
    responders = {
        "qrx": Bb84Responder,
        "bb84.": Bb84Responder,
        "tele.": TeleportResponder,
        "dense.": SuperdenseResponder,
    }
    h = CommsHarness(QuantumNetwork(np.random.default_rng(5)), responders)
    for kind, ex in (
        ("qkd", Qkd(h.context("q01", "t1"), QkdParams(peer="q02", bits=8192))),
        ("teleport", Teleport(h.context("q01", "t2"), TeleportParams(peer="q02", state=((0.6, 0.0), (0.0, 0.8))))),
        ("superdense", Superdense(h.context("q01", "t3"), SuperdenseParams(peer="q02", messages=(0, 3, 1)))),
    ):
        step = h.run("q01", ex, max_ticks=20_000)
        assert step.error is None and step.result is not None, step.error
        out[kind] = step.result
    return out


@pytest.fixture(scope="module")
def real() -> dict[str, dict[str, Any]]:
    return {**_runtime_results(), **_comms_results()}


def test_every_kind_has_a_result_model() -> None:
    assert set(RESULTS_BY_KIND) == set(TASK_KINDS)


@pytest.mark.parametrize("kind", sorted(RESULTS_BY_KIND))
def test_a_qubots_real_result_validates_and_round_trips(real, kind) -> None:  # type: ignore[no-untyped-def]
    raw = real[kind]
    model = parse_result(kind, raw)
    assert type(model) is RESULTS_BY_KIND[kind]
    assert model.model_dump() == raw  # what the executor put on the wire is the model's dump
    assert type(model).model_validate(model.model_dump()) == model
    line = result_summary(kind, raw)
    assert line and "=" not in line  # the kind's own summary, not the plain-field fallback


def test_summaries_read_the_models_attributes(real) -> None:  # type: ignore[no-untyped-def]
    learn = parse_result("learn", real["learn"])
    assert result_summary("learn", real["learn"]).startswith(f"qrl, {learn.episodes} episodes")  # type: ignore[attr-defined]
    dense = parse_result("superdense", real["superdense"])
    assert result_summary("superdense", real["superdense"]).startswith(f"{dense.recovered}/3 messages")  # type: ignore[attr-defined]


def test_a_bad_result_is_one_line_and_the_summary_falls_back(real) -> None:  # type: ignore[no-untyped-def]
    bad = {**real["navigate"], "moves": "many"}
    with pytest.raises(BadResult) as err:
        parse_result("navigate", bad)
    assert "\n" not in str(err.value) and "moves" in str(err.value)
    assert "moves=many" in result_summary("navigate", bad)  # the raw dict's plain fields
    with pytest.raises(BadResult, match="no result model"):
        parse_result("dance", {})


def test_the_dispatcher_counts_notes_and_keeps_a_bad_result() -> None:
    h = Harness()
    h.appear("q01")
    good, _ = h.submit(req("r1"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    h.event(good.task_id, "q01", 1, "started", seq=1)
    hostile = {"cell": "everywhere", "moves": -3}
    actions = h.event(good.task_id, "q01", 1, "completed", seq=2, result=hostile)
    rec = h.d.get(good.task_id)
    assert rec.state == "completed" and rec.result == hostile  # kept as the qubot sent it
    assert h.d.stats["bad-result"] == 1
    notes = [a.text for a in actions if type(a).__name__ == "Note" and a.level == "warning"]
    assert len(notes) == 1 and "bad result" in notes[0] and "\n" not in notes[0]


def test_qkd_keeps_its_per_peer_state_in_one_typed_object() -> None:
    """The communication QCU holds one QkdState (the keys per peer, Bob's sessions), and
    both sides' keys after a run are read from it, not from loose attributes."""
    from qubot_fleet.robot.tasks.qkd.bob import BobShared
    from qubot_fleet.robot.tasks.qkd.keys import QkdState, keystore, qkd_state

    h = CommsHarness(QuantumNetwork(np.random.default_rng(5)), {"qrx": Bb84Responder, "bb84.": Bb84Responder})
    step = h.run("q01", Qkd(h.context("q01", "t1"), QkdParams(peer="q02", bits=8192)), max_ticks=20_000)
    assert step.error is None, step.error
    alice, bob = (h.robots[q].mqcu.communication.held for q in ("q01", "q02"))
    assert isinstance(alice, QkdState) and isinstance(bob, QkdState)
    assert isinstance(bob.bob, BobShared) and bob.bob.finished  # Bob's answers to the ended session
    assert alice.keys.get("q02") == bob.keys.get("q01") is not None
    assert qkd_state(h.robots["q01"]) is alice and keystore(h.robots["q02"]) is bob.keys
    assert not hasattr(h.robots["q01"].mqcu.communication, "keys")
