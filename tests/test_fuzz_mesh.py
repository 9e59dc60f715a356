"""Hypothesis fuzzes a live qubot and a live mainframe over the mesh (real processes).

Every queryable (the mainframe's submit, tasks, tasks/<id>, tasks/<id>/cancel; the qubot's
bid and assign) and every subscribed key (the mainframe's qubot/*/event, qubot/*/state
and liveliness tokens; the qubot's qcomm inbox) gets random bytes, invalid JSON, JSON of
the wrong schema, valid messages with a required field taken out, huge payloads, and
keys or selector parameters that break the contract. What must hold:

- nothing crashes: both processes are alive at the end and still answer, and the
  mainframe's recorder (subscribed to everything) stores undecodable payloads as such;
- every bad input is answered (a query gets exactly one reply, an error) and counted,
  exactly once, in what the process publishes (MainframeState.rejected,
  QubotState.rejected), and logged in one `rejected <reason> on <key>` line;
- valid traffic keeps flowing: a task submitted before the fuzzing completes during
  it, one submitted after completes too, and the qubot's state `seq` has no gap.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from conftest import Processes, Supervised, start_router, wait_until
from faults_harness import KEYS, Heard, observe, seq_gaps, start_mainframe, start_qubot, submit, wait_task
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import MAX_PAYLOAD, encode

pytestmark = pytest.mark.slow
REJECTED_LINE = re.compile(r"rejected [\w-]+ on ")


@dataclass
class Live:
    session: Any
    heard: Heard
    mainframe: Supervised
    qubot: Supervised
    expected: dict[str, int] = field(default_factory=lambda: {"mainframe": 0, "qubot": 0})
    sent: int = 0


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    from qubot_fleet.mesh.session import MeshOptions, open_session

    procs = Processes()
    try:
        router = start_router(procs)
        q = start_qubot(procs, "q01", "0,0", router.mesh_args, rate=5, seed=1)
        folder = tmp_path_factory.mktemp("fuzz")
        # with a recording: its subscriber (to everything) meets every bad payload too
        mf = start_mainframe(procs, folder / "fleet.db", router.mesh_args, record=folder / "fuzz.mcap")
        with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
            heard, subs = observe(session)
            mf.wait_for("mainframe ready", 60)
            q.wait_for("qubot q01 ready", 60)
            wait_until(lambda: any("q01" in s.qubots for s in heard.mainframe_states()), 20, "q01 seen")
            # its token comes before its first state: wait for the state stream itself
            wait_until(lambda: any(s.id == "q01" for _, s in heard.qubot_states()), 20, "q01 states heard")
            yield Live(session, heard, mf, q)
            for sub in subs:
                sub.undeclare()
    finally:
        procs.close()


# ---- what to send ---------------------------------------------------------------------------


def _example(model: type) -> dict[str, Any]:
    rec = m.TaskRecord(
        task_id="t0001",
        request_id="r",
        kind="navigate",
        params={"goal": [1, 1]},
        priority=5,
        state="queued",
        attempts=0,
        created_ns=1,
        updated_ns=1,
    )
    samples: dict[type, Any] = {
        m.TaskRequest: m.TaskRequest(request_id="r", kind="navigate", params={"goal": [1, 1]}),
        m.TaskRecord: rec,
        m.Assignment: m.Assignment(task=rec, attempt=1, op="run", stamp_ns=1),
        m.TaskEvent: m.TaskEvent(
            task_id="t0001", qubot="q01", attempt=1, event="started", seq=0, stamp_ns=1, cell=(0, 0)
        ),
        m.QubotState: m.QubotState(id="q01", seq=0, stamp_ns=1, cell=(0, 0), status="idle"),
        m.QcommMessage: m.QcommMessage(
            sender="q02", receiver="q01", channel="qkd", session="s", seq=0, stamp_ns=1, body={}
        ),
    }
    return json.loads(encode(samples[model]))


def missing_field(model: type) -> st.SearchStrategy[bytes]:
    """A valid message of `model` with one required field taken out."""
    base = _example(model)
    required = sorted(n for n, f in model.model_fields.items() if f.is_required())
    return st.sampled_from(required).map(lambda n: json.dumps({k: v for k, v in base.items() if k != n}).encode())


JSONISH = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=8,
)
FIELDS = [
    "task_id",
    "request_id",
    "kind",
    "params",
    "attempt",
    "op",
    "task",
    "qubot",
    "seq",
    "event",
    "stamp_ns",
    "id",
    "cell",
    "status",
    "sender",
    "receiver",
    "channel",
    "body",
    "goal",
]
HUGE = [
    b"x" * (MAX_PAYLOAD + 1),
    json.dumps({"request_id": "r", "kind": "navigate", "pad": "a" * MAX_PAYLOAD}).encode(),
]


def junk(model: type) -> st.SearchStrategy[bytes]:
    return st.one_of(
        st.binary(max_size=256),  # random bytes
        st.text(max_size=80).map(lambda t: ("{" + t).encode()),  # invalid JSON (mostly)
        st.dictionaries(st.sampled_from(FIELDS), JSONISH, max_size=5).map(lambda d: json.dumps(d).encode()),
        JSONISH.map(lambda v: json.dumps(v).encode()),  # any JSON, mostly not an object
        missing_field(model),
        st.sampled_from(HUGE),
        st.just(b""),
    )


BAD_ID = st.from_regex(r"[A-Z_.][A-Za-z0-9_.-]{0,10}", fullmatch=True) | st.just("q" * 100)

# (kind, key, payload strategy, who counts it)
QUERY_PAYLOAD = [
    ("query", KEYS.mainframe_submit, m.TaskRequest, "mainframe"),
    ("query", KEYS.qubot_bid("q01"), m.TaskRecord, "qubot"),
    ("query", KEYS.qubot_assign("q01"), m.Assignment, "qubot"),
]
PUT_PAYLOAD = [
    ("put", KEYS.qubot_event("q01"), m.TaskEvent, "mainframe"),
    ("put", KEYS.qubot_state("q09"), m.QubotState, "mainframe"),  # a stranger's key: q01's seq stays clean
    ("put", KEYS.qcomm("q02", "q01", "qkd"), m.QcommMessage, "qubot"),
]


def bad_key_case() -> st.SearchStrategy[tuple[str, str, bytes, str]]:
    base = KEYS.base
    return st.one_of(
        BAD_ID.map(lambda b: ("query", f"{base}/mainframe/tasks/{b}", b"", "mainframe")),
        BAD_ID.map(lambda b: ("query", f"{base}/mainframe/tasks/{b}/cancel", b"", "mainframe")),
        st.from_regex(r"t9[0-9]{3}", fullmatch=True).map(
            lambda t: ("query", f"{base}/mainframe/tasks/{t}", b"", "mainframe")
        ),
        st.from_regex(r"[a-z]{1,8}", fullmatch=True)
        .filter(lambda s: s not in ("queued", "assigned", "underway", "completed", "failed", "canceled"))
        .map(lambda s: ("query", f"{base}/mainframe/tasks?state={s}", b"", "mainframe")),
        st.from_regex(r"[a-z]{1,8}", fullmatch=True)
        .filter(lambda s: s != "state")
        .map(lambda s: ("query", f"{base}/mainframe/tasks?{s}=1", b"", "mainframe")),
        st.tuples(BAD_ID, st.sampled_from(["event", "state"])).map(
            lambda t: ("put", f"{base}/qubot/{t[0]}/{t[1]}", b"{}", "mainframe")
        ),
        BAD_ID.map(
            lambda b: (
                "put",
                f"{base}/qcomm/{b}/q01/qkd",
                encode(
                    m.QcommMessage(sender="q02", receiver="q01", channel="qkd", session="s", seq=0, stamp_ns=1, body={})
                ),
                "qubot",
            )
        ),
    )


def payload_case() -> st.SearchStrategy[tuple[str, str, bytes, str]]:
    cases = [
        st.tuples(st.just(k), st.just(key), junk(model), st.just(who))
        for k, key, model, who in QUERY_PAYLOAD + PUT_PAYLOAD
    ]
    return st.one_of(*cases)


def send(live: Live, case: tuple[str, str, bytes, str]) -> None:
    import zenoh

    kind, key, payload, who = case
    if kind == "put":
        # BLOCK, not zenoh's default DROP: a burst of puts on a loaded machine may otherwise be
        # dropped in a full queue, and what is tested is the count of what arrives, not delivery
        live.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
        live.expected[who] += 1
        live.sent += 1
        return
    replies = list(live.session.get(key, zenoh.handlers.FifoChannel(16), payload=payload or None, timeout=5.0))
    assert len(replies) == 1, f"{key}: {len(replies)} replies to a bad query"
    assert replies[0].ok is None, f"{key} accepted {payload[:80]!r}"
    err = json.loads(replies[0].err.payload.to_bytes())
    assert set(err) >= {"error", "detail"} and err["error"], err
    live.expected[who] += 1
    live.sent += 1


def published_rejections(live: Live) -> dict[str, int]:
    mf = live.heard.mainframe_states()
    qb = [s for _, s in live.heard.qubot_states() if s.id == "q01"]
    return {
        "mainframe": sum(mf[-1].rejected.values()) if mf else 0,
        "qubot": sum(max(qb, key=lambda s: s.seq).rejected.values()) if qb else 0,
    }


# ---- the test ---------------------------------------------------------------------------------


def test_fuzzed_input_is_refused_counted_and_logged_while_valid_traffic_flows(live: Live) -> None:
    before = published_rejections(live)
    seq_start = max(s.seq for _, s in live.heard.qubot_states() if s.id == "q01")
    during = submit(live.session, (12, 12))  # 24 moves at 5 Hz: runs through the fuzzing

    @settings(
        max_examples=150,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example],
    )
    @given(case=st.one_of(payload_case(), bad_key_case()))
    def fuzz(case: tuple[str, str, bytes, str]) -> None:
        send(live, case)

    t0 = time.monotonic()
    fuzz()
    # liveliness tokens with keys the contract forbids: each PUT and DELETE is refused
    for bad in ("Q01", "q01.x"):
        key = f"{KEYS.base}/qubot/{bad}"
        refused = live.mainframe.line_count
        token = live.session.liveliness().declare_token(key)
        # the PUT refused (its log line) before the DELETE is sent, so each is its own input
        live.mainframe.wait_until(
            lambda key=key, n=refused: any(key in x and REJECTED_LINE.search(x) for x in live.mainframe.lines(n)),
            10,
            f"the token {key} refused",
        )
        token.undeclare()
        live.expected["mainframe"] += 2
    elapsed = time.monotonic() - t0

    want = {who: before[who] + n for who, n in live.expected.items()}
    try:
        wait_until(lambda: published_rejections(live) == want, 15, "every rejection published")
    finally:
        print(
            f"\nfuzz: {live.sent} bad inputs in {elapsed:.1f} s; expected {live.expected}; "
            f"published before {before}, now {published_rejections(live)}"
        )
    assert published_rejections(live) == want  # counted exactly once each, none twice

    for child, who in ((live.mainframe, "mainframe"), (live.qubot, "qubot")):
        assert child.proc.poll() is None, f"{child.name} died:\n{child.output()[-3000:]}"
        logged = sum(1 for line in child.lines() if REJECTED_LINE.search(line))
        assert logged == want[who], f"{child.name}: {logged} 'rejected' log lines for {want[who]} rejections"
        assert "Traceback" not in child.output(), child.output()[-3000:]

    rec_stats = live.heard.mainframe_states()[-1].recorder
    assert rec_stats["errors"] == 0 and rec_stats["undecodable"] > 0, rec_stats  # kept as raw, not a crash
    assert (
        wait_task(live.session, during.task_id, lambda r: r.state in m.FINAL_STATES, 40, "final").state == "completed"
    )
    after = wait_task(
        live.session, submit(live.session, (0, 0)).task_id, lambda r: r.state in m.FINAL_STATES, 40, "final"
    )
    assert after.state == "completed", after.history
    states = [(t, s) for t, s in live.heard.qubot_states() if s.id == "q01" and s.seq >= seq_start]
    assert not seq_gaps(states, "q01"), seq_gaps(states, "q01")[:10]
    assert len(states) > 20
