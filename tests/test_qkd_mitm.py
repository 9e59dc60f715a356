"""Wegman-Carter authentication of BB84's classical channel, in process: a man in the middle
who alters a message, an impostor without the secret, pads never used twice, restarts."""

from __future__ import annotations

import dataclasses

import numpy as np
from comms_harness import Harness

from qubot_fleet.quantum.network import QuantumNetwork
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Outgoing
from qubot_fleet.robot.tasks.qkd.alice import Bb84Responder, Qkd
from qubot_fleet.robot.tasks.qkd.keys import KeyStore, keystore, qkd_state
from qubot_fleet.tasks.params import QkdParams

RESPONDERS = {"qrx": Bb84Responder, "bb84.": Bb84Responder}
BITS = 16384  # a key at QBER 1% and the default tolerance (the finite-key bound: ~13,600)


def harness(**kw) -> Harness:
    return Harness(QuantumNetwork(np.random.default_rng(5), **kw.pop("net", {})), RESPONDERS, **kw)


def run(h: Harness, task: str = "t1") -> dict:
    step = h.run("q01", Qkd(h.context("q01", task), QkdParams(peer="q02", bits=BITS)), max_ticks=20_000)
    # an aborted run is a failed task (no key): its error says why, its result what was measured
    assert (step.error is None) == (not step.result["aborted"]), (step.error, step.result.get("reason"))
    return step.result


class Mitm:
    """Alters the first message on one channel (or only watches, when `alter` is None)."""

    def __init__(self, channel: str, alter=None) -> None:
        self.channel, self.alter, self.seen, self.altered = channel, alter, 0, 0

    def __call__(self, sender: str, out: Outgoing) -> Outgoing:
        if out.channel != self.channel:
            return out
        self.seen += 1
        if self.alter is None or self.altered:
            return out
        self.altered += 1
        return dataclasses.replace(out, body=self.alter(dict(out.body)))


def flip_first_parity(body: dict) -> dict:
    return dict(body, parities=[1 - body["parities"][0], *body["parities"][1:]])


def no_new_key(h: Harness) -> bool:
    return all(
        keystore(h.robots[a]).get(b) is None
        and [s.segment_id for s in keystore(h.robots[a]).pool(b).segments] == ["psk"]
        for a, b in (("q01", "q02"), ("q02", "q01"))
    )


def test_a_relay_that_alters_nothing_changes_nothing() -> None:
    mitm = Mitm("bb84.ans")
    h = harness(tamper=mitm)
    res = run(h)
    assert mitm.seen > 0 and not res["aborted"] and res["authenticated"] and res["keys_equal"]


def test_one_altered_sample_bit_aborts_the_exchange_and_no_key_is_kept() -> None:
    # a change the protocol itself would never notice (the QBER estimate moves by 1/k):
    # only the tags catch it, when Bob checks Alice's
    mitm = Mitm("bb84.sample", lambda body: dict(body, bits=[1 - body["bits"][0], *body["bits"][1:]]))
    h = harness(tamper=mitm, net={"depolarize": 0.02})
    res = run(h)
    assert mitm.altered == 1
    assert res["aborted"] and res["final_length"] == 0
    assert res["reason"].startswith("peer aborted: authentication failed: q01's tag does not match"), res["reason"]
    assert no_new_key(h)


def test_an_altered_parity_aborts_too() -> None:
    # a wrong block parity is one Cascade can never reconcile: Bob finds the parities
    # inconsistent (more flips than bits) and aborts before the tags are compared
    mitm = Mitm("bb84.ans", flip_first_parity)
    h = harness(tamper=mitm, net={"depolarize": 0.02})
    res = run(h)
    assert mitm.altered == 1 and res["aborted"]
    assert "Cascade does not converge" in res["reason"] or "authentication failed" in res["reason"], res["reason"]
    assert no_new_key(h)


def test_a_forged_confirmation_leaves_alice_without_the_key() -> None:
    mitm = Mitm("bb84.done", lambda body: dict(body, tag="0" * 16))
    h = harness(tamper=mitm)
    res = run(h)
    assert res["aborted"] and res["reason"].startswith("authentication failed: q02's tag does not match")
    assert keystore(h.robots["q01"]).get("q02") is None
    # Bob, who saw Alice's valid tag, kept his key: the two differ until the next run
    assert keystore(h.robots["q02"]).get("q01") is not None


def test_an_impostor_without_the_shared_secret_gets_no_key() -> None:
    h = harness(preshare=False)
    keystore(h.robots["q01"]).preshare("q02", bytes(range(64)))  # not the secret q02 holds
    keystore(h.robots["q02"]).preshare("q01", bytes(range(1, 65)))
    res = run(h)
    assert res["aborted"] and "authentication failed" in res["reason"]
    assert keystore(h.robots["q02"]).get("q01") is None


def test_without_any_secret_the_run_refuses_before_sending_a_qubit() -> None:
    h = harness(preshare=False)
    res = run(h)
    assert res["aborted"] and res["authenticated"] is False
    assert res["reason"].startswith("no authentication key shared with q02") and "--qkd-secret" in res["reason"]
    assert h.seq == 0  # nothing was sent


def test_bob_refuses_pads_already_used_and_alice_moves_past_them() -> None:
    h = harness()
    assert not run(h, "t1")["aborted"]
    # Alice restarts: her store is made afresh from the deployment's secret, so she would
    # use the pre-shared bits from 0 again; Bob remembers using 0..191 and refuses
    secret = keystore(h.robots["q02"]).pool("q01").segments[0]
    fresh = KeyStore()
    fresh.pool("q02").add("psk", secret.bits)
    qkd_state(h.robots["q01"]).keys = fresh
    res = run(h, "t2")
    assert res["aborted"] and "already used" in res["reason"]
    assert fresh.pool("q02").segments[0].used == 192  # moved up to where Bob is
    res = run(h, "t3")
    assert not res["aborted"] and res["auth_segment"] == "psk"


def test_a_peer_that_lost_the_kept_bits_is_met_with_the_pre_shared_secret() -> None:
    h = harness()
    assert not run(h, "t1")["aborted"]
    bob: Qubot = h.robots["q02"]
    pools = keystore(bob).pool("q01")
    pools.drop("t1-1")  # Bob restarted: only the pre-shared secret came back
    res = run(h, "t2")
    assert res["aborted"] and "no authentication segment t1-1" in res["reason"]
    res = run(h, "t3")
    assert not res["aborted"] and res["auth_segment"] == "psk"
