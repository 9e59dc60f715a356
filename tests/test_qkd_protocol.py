"""BB84 executor and responder driven in-process (no mesh): keys, QBER, Eve, lossy mesh."""

from __future__ import annotations

import math

import numpy as np
import pytest
from comms_harness import Harness

from qubot_fleet.quantum.network import QuantumNetwork
from qubot_fleet.robot.tasks.qkd import alice as comms_qkd
from qubot_fleet.robot.tasks.qkd.alice import Bb84Responder, Qkd
from qubot_fleet.robot.tasks.qkd.keys import keystore, toeplitz_hash
from qubot_fleet.tasks.params import QkdParams


def run_qkd(bits: int, drop: float = 0.0, fails: bool = False, **net) -> tuple[Harness, dict]:
    h = Harness(
        QuantumNetwork(np.random.default_rng(5), **net), {"qrx": Bb84Responder, "bb84.": Bb84Responder}, drop=drop
    )
    step = h.run("q01", Qkd(h.context("q01", "t1"), QkdParams(peer="q02", bits=bits)), max_ticks=20_000)
    assert (step.error is not None) == fails, step.error
    assert step.result is not None
    return h, step.result


@pytest.mark.parametrize("noise", [{}, {"depolarize": 0.02}, {"loss": 0.3}])
def test_both_qubots_keep_the_same_final_key(noise: dict) -> None:
    # 16384 qubits: ~8200 sifted (~5700 with 30% loss); at QBER 1% and the default tolerance
    # 0.05 the finite-key bound needs ~13,600 qubits (the task's advice at 8192), so a key
    # is left in all three
    h, res = run_qkd(16384, **noise)
    a, b = keystore(h.robots["q01"]).get("q02"), keystore(h.robots["q02"]).get("q01")
    assert a is not None and a == b
    assert not res["aborted"] and res["keys_equal"]
    assert res["final_length"] == res["finite_key"]["length"] > 0
    # depolarizing p flips a sifted bit with probability p/2; margin 5 sigma of the sample
    p = noise.get("depolarize", 0.0)
    assert abs(res["qber"] - p / 2) < 5 * math.sqrt(max(p / 2 * (1 - p / 2), 1e-4) / res["sample_size"])


def test_eve_gives_a_quarter_qber_and_the_task_aborts() -> None:
    h, res = run_qkd(4096, fails=True, eavesdrop=("q01", "q02"))
    sigma = math.sqrt(0.25 * 0.75 / res["sample_size"])
    assert abs(res["qber"] - 0.25) < 4 * sigma  # margin: 4 sigma (~0.08)
    assert res["aborted"] and res["final_length"] == 0
    assert keystore(h.robots["q01"]).get("q02") is None and keystore(h.robots["q02"]).get("q01") is None


def test_a_lossy_mesh_only_costs_retransmissions(monkeypatch) -> None:
    monkeypatch.setattr(comms_qkd.Qkd, "resend_s", 0.0)  # resend on the first silent tick
    h, res = run_qkd(16384, drop=0.2, depolarize=0.02)
    assert h.dropped > 0 and res["resent"] > 0
    assert res["keys_equal"] and keystore(h.robots["q01"]).get("q02") == keystore(h.robots["q02"]).get("q01")


def test_toeplitz_hash_matches_the_matrix() -> None:
    rng = np.random.default_rng(1)
    key, m = rng.integers(2, size=300), 120
    seed = rng.integers(2, size=300 + m - 1)
    T = np.array([[seed[i - j + 299] for j in range(300)] for i in range(m)])
    assert np.array_equal(toeplitz_hash(key, seed, m), (T @ key) % 2)


def test_a_second_run_is_authenticated_by_bits_kept_from_the_first() -> None:
    h = Harness(QuantumNetwork(np.random.default_rng(5)), {"qrx": Bb84Responder, "bb84.": Bb84Responder})
    first = h.run("q01", Qkd(h.context("q01", "t1"), QkdParams(peer="q02", bits=8192))).result
    assert first["authenticated"] is True and first["auth_segment"] == "psk" and first["keys_equal"]
    assert first["auth_bits_used"] == 192 and first["auth_bits_kept"] == 192
    assert first["key_length"] == first["final_length"] - 192 > 0
    old = keystore(h.robots["q02"]).get("q01")
    second = h.run("q01", Qkd(h.context("q01", "t2"), QkdParams(peer="q02", bits=8192))).result
    assert second["authenticated"] is True and second["auth_segment"] == "t1-1" and not second["aborted"]
    new = keystore(h.robots["q02"]).get("q01")
    assert new == keystore(h.robots["q01"]).get("q02") and new != old  # renewed on both sides
    # the psk's first 192 bits and all of t1-1 are used, on both sides alike
    for me, peer in (("q01", "q02"), ("q02", "q01")):
        used = {s.segment_id: s.used for s in keystore(h.robots[me]).pool(peer).segments}
        assert used == {"psk": 192, "t1-1": 192, "t2-1": 0}


def test_a_requeued_attempt_of_the_same_task_runs_a_fresh_protocol() -> None:
    from qubot_fleet.robot.tasks.base import TaskContext

    h = Harness(QuantumNetwork(np.random.default_rng(5)), {"qrx": Bb84Responder, "bb84.": Bb84Responder})
    first = h.run("q01", Qkd(h.context("q01", "t1"), QkdParams(peer="q02", bits=8192))).result
    key1 = keystore(h.robots["q01"]).get("q02")
    again = h.run("q01", Qkd(TaskContext("q01", h.robots["q01"], "t1", 2), QkdParams(peer="q02", bits=8192))).result
    assert first["keys_equal"] and again["keys_equal"] and again["key_id"] == "t1-2"
    assert keystore(h.robots["q01"]).get("q02") != key1  # Bob did not answer from attempt 1's memory
    assert keystore(h.robots["q02"]).get("q01") == keystore(h.robots["q01"]).get("q02")
