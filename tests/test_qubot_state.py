"""The qubot's fast state payload, and what one real qubot process holds.

The payload (nodes.qubot_state) is built without the QubotState model; here it must be
byte for byte what the model would dump for the same values, validate against the JSON
Schema `protocols` publishes, and decode through the contract as the recorder and the
mainframe decode it.
"""

from __future__ import annotations

import dataclasses
import json
import random
import subprocess
import sys
import time

import jsonschema
import pytest
from conftest import wait_until

from qubot_fleet.bench.measure import rss_bytes
from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import decode, encode
from qubot_fleet.contract.schemas import schema_of
from qubot_fleet.nodes.qubot_state import StateEncoder
from qubot_fleet.robot.traffic import TrafficView

KINDS = ["learn", "navigate", "qkd", "superdense", "survey", "teleport"]


def _states(rng: random.Random, n: int) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    for i in range(n):
        busy = rng.random() < 0.5
        out.append(
            {
                "seq": i * rng.randrange(1, 10**6),
                "stamp_ns": time.time_ns() + rng.randrange(10**12),
                "cell": (rng.randrange(64), rng.randrange(64)),
                "status": "busy" if busy else rng.choice(["idle", "offline"]),
                "task_id": f"t-{rng.randrange(10**6):06d}" if busy else None,
                "goal": (rng.randrange(64), rng.randrange(64)) if busy and rng.random() < 0.7 else None,
                "rejected": {
                    r: rng.randrange(1, 99) for r in rng.sample(["bad-json", "too-large", "qcomm-mismatch"], 2)
                }
                if rng.random() < 0.3
                else {},
                "decisions": {"decisions": rng.randrange(99), "oracle_queries": rng.randrange(999), "gates": 7},
                "moved_ns": time.time_ns() if rng.random() < 0.8 else None,
                "boot_ns": time.time_ns() - 10**9 if rng.random() < 0.8 else None,
                "traffic": TrafficView(
                    rng.randrange(10**6),
                    tuple((rng.randrange(64), rng.randrange(64)) for _ in range(rng.randrange(3))),
                    "q02" if rng.random() < 0.5 else None,
                    (rng.randrange(64), rng.randrange(64)) if rng.random() < 0.5 else None,
                    rng.randrange(10**5),
                )
                if rng.random() < 0.7
                else None,
            }
        )
    return out


def _model_values(values: dict[str, object]) -> dict[str, object]:
    view = values["traffic"]
    return {**values, "traffic": None if view is None else m.TrafficView(**dataclasses.asdict(view))}  # type: ignore[call-overload]


def test_fast_payload_equals_the_model_and_its_schema() -> None:
    enc = StateEncoder("q07", "rooms_with_corridor", KINDS)
    validator = jsonschema.Draft202012Validator(schema_of(m.QubotState))
    for values in _states(random.Random(20), 300):
        fast = enc.encode(**values)  # type: ignore[arg-type]
        model = m.QubotState(id="q07", world="rooms_with_corridor", kinds=KINDS, **_model_values(values))  # type: ignore[arg-type]
        assert fast == encode(model)
        validator.validate(json.loads(fast))
        assert decode(fast, m.QubotState) == model


def test_fast_payload_checks_what_is_constant_once() -> None:
    with pytest.raises(ValueError):
        StateEncoder("Not An Id", "rooms_with_corridor", KINDS)
    with pytest.raises(ValueError):
        StateEncoder("q01", "w" * 200, KINDS)
    world = 'a "quoted" 100% \\ world'
    odd = StateEncoder("q01", world, ["navigate"])  # escaped once, as the model does
    want = m.QubotState(id="q01", seq=1, stamp_ns=2, cell=(3, 4), status="idle", world=world, kinds=["navigate"])
    assert odd.encode(1, 2, (3, 4), "idle") == encode(want)
    with pytest.raises(ValueError, match="QubotStatus"):
        StateEncoder("q01", None, KINDS).encode(0, 0, (0, 0), "asleep")


# Measured 2026-12-15 (docs/performance.md, "What a qubot process holds"): an idle qubot
# 8-20 s after start-up holds 65.0-66.7 MB RSS (68.5-70.2 before issue 20's trimming); the
# dependencies alone (python, numpy, pydantic, a zenoh session) hold 52.2 MB. The bound is
# the largest figure plus 5 %: a qubot that loads its executors or the CLI's whole tree
# again (+3-6 MB) fails it.
RSS_BOUND_MB = 70.0


def test_one_qubot_process_rss_after_start_up(procs, router) -> None:
    child = procs.start("qubot", "--id", "q01", "--rate", "10", *router.mesh_args, name="q01")
    child.wait_for("qubot q01 ready", timeout=30)
    pid = child.pid
    assert pid is not None
    # RSS settles once the session has run a few ticks; take the largest of 2 s of samples
    samples: list[int] = []
    deadline = time.monotonic() + 2.0
    wait_until(lambda: samples.append(rss_bytes(pid)) or time.monotonic() > deadline, 10, "2 s of RSS samples")
    rss_mb = max(samples) / 2**20
    assert rss_mb > 30, f"RSS {rss_mb:.1f} MB: not measuring the qubot"
    assert rss_mb < RSS_BOUND_MB, f"an idle qubot holds {rss_mb:.1f} MB RSS (bound {RSS_BOUND_MB})"


def test_a_qubot_loads_no_executor_until_it_needs_one() -> None:
    """A fresh interpreter: the qubot node's imports hold no executor module and nothing
    optional (qiskit, gymnasium); looking a kind up loads its class, of that kind."""
    code = (
        "import sys, qubot_fleet.nodes.qubot\n"
        "from qubot_fleet.robot.tasks import EXECUTORS, RESPONDERS\n"
        "heavy = [m for m in sys.modules if m.startswith(('qubot_fleet.robot.tasks.', 'qubot_fleet.learning.train',"
        " 'qiskit', 'gym')) and m not in ('qubot_fleet.robot.tasks.base', 'qubot_fleet.robot.tasks.qkd',"
        " 'qubot_fleet.robot.tasks.qkd.keys', 'qubot_fleet.robot.tasks.qkd.finite_key')]\n"
        "print(sorted(heavy))\n"
        "print(all(EXECUTORS[k].params_type.kind == k for k in EXECUTORS))\n"
        "print(sorted({RESPONDERS[p].__name__ for p in RESPONDERS}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    loaded, kinds_ok, responders = out.stdout.splitlines()
    assert loaded == "[]", f"loaded before any task: {loaded}"
    assert kinds_ok == "True"
    assert responders == "['Bb84Responder', 'SuperdenseResponder', 'TeleportResponder']"
