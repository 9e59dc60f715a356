"""Two processes through a real router exchange every message type of the contract."""

from __future__ import annotations

import queue
import sys

import pytest
from conftest import ROOT, Supervised, wait_until

from qubot_fleet.contract import messages as m
from qubot_fleet.contract import qnet as qm
from qubot_fleet.contract import traffic as t_
from qubot_fleet.contract.codec import ENCODING, encode
from qubot_fleet.contract.wire import WIRE_MODELS
from qubot_fleet.mesh.matching import wait_matching
from qubot_fleet.mesh.rpc import call, query

FLEET = "wiretest"


def examples() -> list[m.Message]:
    t = m.now_ns()
    record = m.TaskRecord(
        task_id="t-1",
        request_id="r1",
        kind="navigate",
        params={"goal": [8, 8]},
        state="queued",
        created_ns=t,
        updated_ns=t,
    )
    return [
        m.TaskRequest(request_id="r1", kind="navigate", params={"goal": [8, 8]}, priority=7),
        record,
        m.TaskList(tasks=[record]),
        m.TaskEvent(task_id="t-1", qubot="q01", attempt=1, event="started", seq=0, stamp_ns=t, cell=(4, 4)),
        m.QubotState(id="q01", seq=3, stamp_ns=t, cell=(4, 4), status="idle"),
        m.SensorReading(
            qubot="q01",
            sensor="squid",
            seq=0,
            stamp_ns=t,
            cell=(1, 2),
            value=0.5,
            unit="V",
            field_t=5e-5,
            noise_t=1e-12,
        ),
        m.Bid(task_id="t-1", qubot="q01", cost=24.0),
        m.BidRequest(auction=3, tasks=[record]),
        m.Bids(auction=3, qubot="q01", bids=[m.Bid(task_id="t-1", qubot="q01", cost=24.0)]),
        m.Assignment(task=record, attempt=1),
        m.Ack(task_id="t-1", qubot="q01", attempt=1),
        m.ErrorReply(error="schema", detail="x"),
        m.LivelinessChange(key="qf/a/qubot/q01", kind="put", stamp_ns=t),
        m.MainframeState(seq=0, stamp_ns=t, fleet="a"),
        m.QcommMessage(sender="q01", receiver="q02", channel="bb84", session="s1", seq=0, stamp_ns=t),
        qm.QnetRequest(holder="q01", ops=[qm.QnetOp(op="pair", peer="q02", count=2)]),
        qm.QnetReply(holder="q01", results=[qm.QnetOpResult(handles=["h1.0"], peer_handles=["h1.1"])]),
        qm.QnetState(seq=0, stamp_ns=t, fleet="a", loss=0.0, depolarize=0.1),
        t_.TrafficRequest(qubot="q01", boot_ns=t, report=4, cell=(4, 4), want=[(4, 5)], moving=True),
        t_.TrafficReply(qubot="q01", report=4, granted=[(4, 5)]),
        t_.TrafficDirective(qubot="q02", cell=(3, 3), group=1),
        t_.TrafficTable(),
    ]


def test_every_wire_model_has_an_example() -> None:
    assert {type(x) for x in examples()} == set(WIRE_MODELS)


@pytest.fixture
def echo(procs, router) -> Supervised:
    child = procs.command([sys.executable, str(ROOT / "tests" / "mesh_echo.py"), FLEET, router.endpoint], "echo")
    child.wait_for("echo ready")
    return child


def _wait_for_queryable(session, key: str, timeout: float = 10.0) -> None:
    assert wait_matching(session, key, "queryable", timeout), f"no queryable on {key}"


def test_queryable_round_trip_of_every_type(echo, session) -> None:
    _wait_for_queryable(session, f"qf/{FLEET}/echo/ErrorReply")
    for msg in examples():
        got = call(session, f"qf/{FLEET}/echo/{type(msg).__name__}", type(msg), msg, timeout=5)
        assert got == msg


def test_samples_of_every_type_cross_processes(echo, session) -> None:
    inbox: queue.Queue = queue.Queue()
    sub = session.declare_subscriber(f"qf/{FLEET}/out/*", lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
    try:
        # the echo's subscription is known here (and ours reaches it ahead of our samples)
        assert wait_matching(session, f"qf/{FLEET}/in/ErrorReply", "subscriber", 10), "no echo subscriber"
        want = {type(x).__name__: x for x in examples()}
        for name, msg in want.items():
            session.put(f"qf/{FLEET}/in/{name}", encode(msg), encoding=ENCODING)
        got: dict[str, m.Message] = {}

        def all_back() -> bool:
            while not inbox.empty():
                key, raw = inbox.get()
                name = key.rsplit("/", 1)[-1]
                got[name] = type(want[name]).model_validate_json(raw)
            return len(got) == len(want)

        wait_until(all_back, 15, lambda: f"every type echoed (missing {sorted(set(want) - set(got))})")
        assert got == want
    finally:
        sub.undeclare()


@pytest.mark.parametrize(
    "payload, error",
    [
        (b"{not json", "not-json"),
        (b"\xff\xfe", "not-utf8"),
        (b"[1, 2]", "not-object"),
        (b'{"request_id": "r", "kind": "navigate", "params": {"goal": [1]}}', "schema"),
        (b'{"request_id": "r", "kind": "fly", "params": {}}', "schema"),
        (b'{"request_id": "r", "kind": "navigate", "params": {"goal": [1, 1]}, "priority": 42}', "schema"),
        (b"{" + b" " * (1 << 20) + b"}", "too-large"),
    ],
    ids=["bad-json", "bad-utf8", "array", "missing-field", "unknown-kind", "out-of-range", "oversized"],
)
def test_invalid_queries_get_error_replies_and_service_continues(echo, session, payload, error) -> None:
    key = f"qf/{FLEET}/echo/TaskRequest"
    _wait_for_queryable(session, key)
    replies = []
    handler = session.get(key, payload=payload, encoding=ENCODING, timeout=5)
    for reply in handler:
        replies.append(reply)
    assert len(replies) == 1 and replies[0].err is not None
    err = m.ErrorReply.model_validate_json(replies[0].err.payload.to_bytes())
    assert err.error == error and err.detail
    good = m.TaskRequest(request_id="ok", kind="navigate", params={"goal": [2, 2]})
    assert call(session, key, m.TaskRequest, good, timeout=5) == good


def test_unknown_key_gets_error_reply(echo, session) -> None:
    _wait_for_queryable(session, f"qf/{FLEET}/echo/ErrorReply")
    replies = query(session, f"qf/{FLEET}/echo/NoSuchType", m.ErrorReply, body=m.ErrorReply(error="x"), timeout=5)
    assert len(replies) == 1 and replies[0].error is not None and replies[0].error.error == "unknown-type"


def _careful(raw: bytes, model: type) -> object:
    """The decode path without the one-pass fast path: json.loads, then validation."""
    from qubot_fleet.contract.codec import DecodeError, decode_object

    try:
        return model.model_validate(decode_object(raw))
    except DecodeError as exc:
        return ("refused", exc.reason)
    except Exception:
        return ("refused", "schema")


def _decoded(raw: bytes, model: type) -> object:
    from qubot_fleet.contract.codec import DecodeError, decode

    try:
        return decode(raw, model)
    except DecodeError as exc:
        return ("refused", exc.reason)


@pytest.mark.parametrize("message", examples(), ids=lambda x: type(x).__name__)
def test_the_one_pass_decode_accepts_and_refuses_what_the_careful_path_does(message) -> None:
    """Every wire model, its valid example and hostile variants of it: the fast path
    (pydantic-core parses and validates in one pass) gives the same message or the same
    refusal as json.loads plus validation."""
    raw = encode(message)
    text = raw.decode()
    variants = [
        raw,
        text.replace("{", '{"x": NaN, ', 1).encode(),  # NaN: json.loads takes it, strict JSON does not
        text.replace("{", '{"stamp_ns": 1, "stamp_ns": 2, ', 1).encode(),  # duplicate keys: the last wins
        text.replace('"', '"\\ud800', 1).encode(),  # a lone surrogate in a key
        b"[" * 5000 + b"]" * 5000,  # deep nesting
        raw[:-1],  # cut short
        b"",
        '{"é": 1}'.encode("latin-1"),  # not UTF-8
    ]
    for raw_variant in variants:
        assert _decoded(raw_variant, type(message)) == _careful(raw_variant, type(message)), raw_variant[:60]
