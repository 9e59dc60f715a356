"""The qnet process over a real router: relay with Eve, ops queryable, CHSH experiment."""

from __future__ import annotations

import json
import math
import queue

import pytest

from qubot_fleet.contract import messages as m
from qubot_fleet.contract import qnet as qm
from qubot_fleet.contract.codec import decode, encode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.matching import wait_matching
from qubot_fleet.mesh.rpc import RequestError, call

K = Keys("default")
PLUS = [[math.sqrt(0.5), 0.0], [math.sqrt(0.5), 0.0]]


def test_relay_applies_eve_on_her_link_only_and_ops_check_the_holder(procs, router, session) -> None:
    qnet = procs.start("qnet", "--eavesdrop", "q01,q02", "--seed", "5", *router.mesh_args)
    qnet.wait_for("qnet ready")
    got: queue.Queue = queue.Queue()
    sub = session.declare_subscriber(
        K.qcomm_to("q02"), lambda s: got.put((str(s.key_expr), bytes(s.payload.to_bytes())))
    )
    sub3 = session.declare_subscriber(
        K.qcomm_to("q03"), lambda s: got.put((str(s.key_expr), bytes(s.payload.to_bytes())))
    )
    for to in ("q02", "q03"):  # qnet's relay subscription is known here before anything is sent
        assert wait_matching(session, K.qcomm("q01", to, "qtx"), "subscriber", timeout=10), qnet.output()
    for to in ("q02", "q03"):
        msg = m.QcommMessage(
            sender="q01",
            receiver=to,
            channel="qtx",
            session="s1",
            seq=0,
            stamp_ns=m.now_ns(),
            body={"qubits": [PLUS] * 400},
        )
        session.put(K.qcomm("q01", to, "qtx"), encode(msg))
    seen = {}
    while len(seen) < 2:
        try:
            key, payload = got.get(timeout=10)
        except queue.Empty:
            raise AssertionError(qnet.output()) from None
        if key.endswith("/qrx"):
            seen[key.split("/")[4]] = decode(payload, m.QcommMessage)
    eve = seen["q02"].body["qubits"]
    collapsed = sum(abs(q[0][0] ** 2 - 0.5) > 0.4 for q in eve)
    assert 140 < collapsed < 260  # Eve measures in Z half the time: Binomial(400, 1/2), > 5 sigma
    assert all(abs(q[0][0] ** 2 - 0.5) < 1e-9 for q in seen["q03"].body["qubits"])  # no Eve on q01-q03
    sub.undeclare()
    sub3.undeclare()

    req = qm.QnetRequest(holder="q01", ops=[qm.QnetOp(op="pair", peer="q02", count=2)])
    reply = call(session, K.qnet_ops("q01"), qm.QnetReply, req, timeout=5)
    mine, theirs = reply.results[0].handles, reply.results[0].peer_handles
    with pytest.raises(RequestError, match="not-holder"):  # q02 may not measure q01's halves
        call(
            session,
            K.qnet_ops("q02"),
            qm.QnetReply,
            qm.QnetRequest(holder="q02", ops=[qm.QnetOp(op="measure", handles=mine)]),
            timeout=5,
        )
    with pytest.raises(RequestError, match="holder-mismatch"):  # the key names the holder
        call(session, K.qnet_ops("q02"), qm.QnetReply, req, timeout=5)
    a = call(
        session,
        K.qnet_ops("q01"),
        qm.QnetReply,
        qm.QnetRequest(holder="q01", ops=[qm.QnetOp(op="measure", handles=mine, bases=["x"])]),
        timeout=5,
    )
    b = call(
        session,
        K.qnet_ops("q02"),
        qm.QnetReply,
        qm.QnetRequest(holder="q02", ops=[qm.QnetOp(op="measure", handles=theirs, bases=["x"])]),
        timeout=5,
    )
    assert a.results[0].bits == b.results[0].bits


def test_chsh_experiment_gives_2_sqrt2_times_1_minus_p(procs) -> None:
    args = ["experiment", "chsh", "--pairs", "1000", "--seed", "11", "--json"]
    # both at once: each has its own router and qnet
    runs = {p: procs.start(*args, "--depolarize", str(p), name=f"chsh-{p}") for p in (0.0, 0.25)}
    for p, run in runs.items():
        assert run.wait_exit(90) == 0, run.tail(30)
        res = json.loads(next(line for line in reversed(run.lines()) if line.startswith("{")))
        want = 2 * math.sqrt(2) * (1 - p)
        # margin: 4 standard errors of the estimate (sigma ~ 0.09 for 1000 pairs)
        assert abs(res["s"] - want) < 4 * res["sigma"], res
        assert res["sigma"] < 0.11
        if p == 0:
            assert res["s"] > 2.4  # well above the classical bound 2
