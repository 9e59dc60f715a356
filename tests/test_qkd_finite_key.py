"""The finite-key bound (Tomamichel, Lim, Gisin, Renner 2012, Eq. 2): a hand calculation,
the issue's demo block, the minimum block size, and a run that aborts naming it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from comms_harness import Harness

from qubot_fleet.quantum.network import QuantumNetwork
from qubot_fleet.robot.tasks.qkd.alice import SAMPLE_FRACTION, Bb84Responder, Qkd
from qubot_fleet.robot.tasks.qkd.finite_key import (
    binary_entropy,
    fluctuation,
    key_length,
    min_sifted_length,
    sample_size,
)
from qubot_fleet.robot.tasks.qkd.keys import keystore
from qubot_fleet.tasks.params import QkdParams


def test_eq2_against_a_hand_calculation() -> None:
    # n = 10000 key bits, k = 2500 sample bits, Q_tol = 0.02, leak_EC = 1500,
    # eps_sec = 1e-10, eps_cor = 1e-15.  By hand (a calculator, 6+ digits):
    #   (n + k)/(n k) = 12500 / 25e6          = 5.0e-4
    #   (k + 1)/k     = 2501 / 2500           = 1.0004
    #   smoothing eps = eps_sec / 4 (finite_key.EPS_SPLIT), so ln(1/eps) = ln(4e10)
    #                 = ln 4 + 10 ln 10 = 1.386294 + 23.025851 = 24.412145
    #   mu = sqrt(5.0e-4 * 1.0004 * 24.412145) = sqrt(0.01221096) = 0.1105032
    #   h(0.1305032): 0.1305032 * 2.937843 + 0.8694968 * 0.2017474 = 0.383399 + 0.175419
    #               = 0.558817
    #   n (1 - h) = 10000 * 0.441183 = 4411.83
    #   log2(2 / (1e-20 * 1e-15)) = 1 + 35 log2 10 = 1 + 116.267483 = 117.267483
    #   l = floor(4411.83 - 1500 - 117.27) = floor(2794.57) = 2794
    fk = key_length(10_000, 2_500, 0.02, 1_500, 1e-10, 1e-15)
    assert fk.mu == pytest.approx(0.1105032, abs=1e-6)
    assert fk.entropy == pytest.approx(0.558817, abs=2e-5)
    assert fk.privacy == pytest.approx(4411.83, abs=0.2)
    assert fk.log_term == pytest.approx(117.267483, abs=1e-5)
    assert fk.length == 2794
    assert (fk.epsilon_sec, fk.epsilon_cor, fk.n, fk.k, fk.leak_ec) == (1e-10, 1e-15, 10_000, 2_500, 1_500)
    assert "Tomamichel" in fk.bound and "Eq. (2)" in fk.bound


def test_the_demo_block_of_the_issue_leaves_no_key_and_larger_blocks_do() -> None:
    # ~384 key bits and 128 sampled (1024 qubits): mu = sqrt(512/49152 * 129/128 * 24.41)
    # = 0.506 > 1/2, h truncated at 1: nothing is left even with no error and no leak at all
    fk = key_length(384, 128, 0.0, 0, 1e-10, 1e-15)
    assert fk.mu == pytest.approx(math.sqrt(512 / 49152 * 129 / 128 * math.log(4e10)), rel=1e-12)
    assert fk.entropy == 1.0 and fk.privacy == 0.0 and fk.length == 0
    # the fluctuation falls as 1/sqrt(k): four times the sample, about half the mu
    assert fluctuation(4 * 10_000, 4 * 2_500, 1e-10) == pytest.approx(fluctuation(10_000, 2_500, 1e-10) / 2, rel=1e-3)
    # looser secrecy leaves more key, never less
    assert key_length(10_000, 2_500, 0.02, 1_500, 1e-6, 1e-15).length > 2794


@pytest.mark.parametrize("qber", [0.0, 0.02, 0.05])
def test_the_minimum_block_is_the_first_that_leaves_a_key(qber: float) -> None:
    def length(sifted: int) -> int:
        k = sample_size(sifted, SAMPLE_FRACTION)
        leak = math.ceil(1.2 * (sifted - k) * binary_entropy(qber)) + 64
        return key_length(sifted - k, k, qber, leak, 1e-10, 1e-15).length

    need = min_sifted_length(qber, 1e-10, 1e-15, SAMPLE_FRACTION, 1.2, extra_leak=64)
    assert need is not None
    assert length(need) >= 1 and length(need - 1) == 0
    assert all(length(int(need * f)) == 0 for f in (0.5, 0.9))
    assert length(2 * need) > 0


def test_no_block_gives_a_key_where_the_asymptotic_rate_is_negative() -> None:
    # 1 - (1 + 1.2) h(Q) <= 0 for h(Q) >= 0.4545, i.e. Q >= 0.098
    assert min_sifted_length(0.10, 1e-10, 1e-15, 0.25, 1.2) is None
    assert min_sifted_length(0.09, 1e-10, 1e-15, 0.25, 1.2) is not None


def run_qkd(bits: int, **net) -> tuple[Harness, dict]:
    h = Harness(QuantumNetwork(np.random.default_rng(5), **net), {"qrx": Bb84Responder, "bb84.": Bb84Responder})
    step = h.run("q01", Qkd(h.context("q01", "t1"), QkdParams(peer="q02", bits=bits)), max_ticks=20_000)
    # an aborted run is a failed task (no key): its error says why, its result what was measured
    assert (step.error is None) == (not step.result["aborted"]), (step.error, step.result.get("reason"))
    return h, step.result


def test_a_short_block_aborts_naming_the_block_that_would_do_and_that_block_does() -> None:
    h, res = run_qkd(1024)
    assert res["aborted"] and res["final_length"] == 0
    assert "leave no key" in res["reason"] and f"use --bits {res['min_bits']} or more" in res["reason"]
    assert "\n" not in res["reason"] and len(res["reason"]) < 120
    assert res["epsilon_sec"] == 1e-10 and res["epsilon_cor"] == 1e-15
    assert res["finite_key"]["length"] == 0 and res["finite_key"]["n"] + res["finite_key"]["k"] == res["sifted_length"]
    assert keystore(h.robots["q01"]).get("q02") is None and keystore(h.robots["q02"]).get("q01") is None
    # the advised number of qubits (20% above the estimate for the sifting's spread) gives a key
    _, res2 = run_qkd(res["min_bits"])
    assert not res2["aborted"] and res2["keys_equal"], res2
    assert res2["sifted_length"] >= res["min_sifted_length"]
    fk = res2["finite_key"]
    assert res2["final_length"] == fk["length"] > 0
    # Alice's parities and Bob's comparisons of them (cascade.leak_ec), and the tags
    assert fk["leak_ec"] == 2 * res2["leaked_bits"] + res2.get("verification_tag_bits", 0)


def test_the_default_block_leaves_a_key_at_the_default_tolerance_and_epsilons() -> None:
    defaults = QkdParams(peer="q02")
    h = Harness(QuantumNetwork(np.random.default_rng(7)), {"qrx": Bb84Responder, "bb84.": Bb84Responder})
    step = h.run("q01", Qkd(h.context("q01", "t1"), defaults), max_ticks=20_000)
    res = step.result
    assert step.error is None and not res["aborted"] and res["key_length"] > 0, step.error
    assert (res["epsilon_sec"], res["epsilon_cor"]) == (defaults.epsilon_sec, defaults.epsilon_cor)
    # the bound is taken at the tolerance fixed in advance, not at the sample's QBER (0 here)
    assert res["qber"] == 0.0 and res["finite_key"]["qber_tol"] == defaults.qber_tolerance > 0


def test_a_sample_above_the_tolerance_fixed_in_advance_aborts() -> None:
    # depolarizing p = 0.2 flips a sifted bit with probability 0.1: below the old 11% line,
    # above the default tolerance 0.05 by 6 sd of a ~1000-bit sample
    h = Harness(
        QuantumNetwork(np.random.default_rng(3), depolarize=0.2), {"qrx": Bb84Responder, "bb84.": Bb84Responder}
    )
    step = h.run("q01", Qkd(h.context("q01", "t1"), QkdParams(peer="q02")), max_ticks=20_000)
    assert step.error is not None and "above the tolerance 0.05 fixed in advance" in step.error
    assert step.result["qber"] > 0.05 and step.result["final_length"] == 0
    loose = QkdParams(peer="q02", qber_tolerance=0.11, bits=8192)
    h = Harness(
        QuantumNetwork(np.random.default_rng(3), depolarize=0.2), {"qrx": Bb84Responder, "bb84.": Bb84Responder}
    )
    step = h.run("q01", Qkd(h.context("q01", "t1"), loose), max_ticks=20_000)
    assert "above the tolerance" not in (step.error or "")  # past the test; too short for a key at 0.11


def test_the_split_of_eps_sec_adds_up_to_eps_sec() -> None:
    from qubot_fleet.robot.tasks.qkd.finite_key import EPS_SPLIT

    assert EPS_SPLIT.total() == pytest.approx(1.0)
    # the log term is 2 log2(1/(2 eps_PA)) + log2(2/eps_cor), the paper's log2(2/(eps_sec^2 eps_cor))
    fk = key_length(10_000, 2_500, 0.02, 0, 1e-10, 1e-15)
    assert fk.log_term == pytest.approx(math.log2(2 / (1e-20 * 1e-15)), rel=1e-12)
    eps = EPS_SPLIT.smoothing * 1e-10
    assert fk.mu == pytest.approx(math.sqrt(12_500 / 25e6 * 2_501 / 2_500 * math.log(1 / eps)), rel=1e-12)
