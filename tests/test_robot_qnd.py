"""QND readout of the sensing QCU's probe: repeatability at the rate the model predicts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qubot_fleet.robot.mqcu import MQCU
from qubot_fleet.robot.qnd import QndModel, SensingQCU, flux_qubit_angle


def _binomial_ok(successes: int, trials: int, p: float, sds: float = 4.0) -> bool:
    return abs(successes - trials * p) < sds * math.sqrt(trials * p * (1 - p)) + 1e-9


def test_ideal_qnd_readout_repeats_and_projects_a_superposition() -> None:
    s = SensingQCU(np.random.default_rng(3), model=QndModel(readout_error=0.0, flip=0.0))
    for flag in (False, True):
        s.encode(flag)
        assert [s.qnd_readout() for _ in range(5)] == [int(flag)] * 5
        assert s.register.probabilities([0])[int(flag)] == pytest.approx(1.0)  # the probe is left as it was
    firsts = []
    for _ in range(400):
        s.sense(math.pi / 2)  # (|0> + |1>)/sqrt 2: the first readout is random, later ones repeat it
        first = s.qnd_readout()
        assert [s.qnd_readout() for _ in range(3)] == [first] * 3
        assert s.register.probabilities([0])[first] == pytest.approx(1.0)  # projected
        firsts.append(first)
    assert _binomial_ok(sum(firsts), 400, 0.5)
    assert s.demolitions == 0 and s.disagreements == 0


@pytest.mark.parametrize("theta", [0.0, 1.1, math.pi / 2, math.pi])
def test_noisy_readouts_agree_at_the_predicted_rate(theta: float) -> None:
    model = QndModel(readout_error=0.05, flip=0.03)
    s = SensingQCU(np.random.default_rng(int(theta * 100)), model=model)
    prepared, ones = 3000, 0
    for _ in range(prepared):
        s.sense(theta)
        ones += s.qnd_readout()
        s.qnd_readout()
    # P(agree) = (1-q)(1-2e(1-e)) + q 2e(1-e) = 0.8788 for e = 5%, q = 3%, whatever theta
    assert model.agreement == pytest.approx(0.97 * (1 - 0.095) + 0.03 * 0.095)
    assert s.pairs == prepared
    assert _binomial_ok(s.pairs - s.disagreements, s.pairs, model.agreement)
    # the first readout follows the Born rule through the readout error
    assert _binomial_ok(ones, prepared, model.first_one(math.sin(theta / 2) ** 2))
    assert _binomial_ok(s.demolitions, 2 * prepared, model.flip)  # back-action: the probe flipped


def test_majority_of_three_readouts_beats_the_readout_error() -> None:
    model = QndModel(readout_error=0.05, flip=0.0)
    s = SensingQCU(np.random.default_rng(9), model=model)
    wrong = 0
    for _ in range(4000):
        s.encode(True)
        wrong += s.majority_readout(3) != 1
    # three independent misreadings: P(majority wrong) = 3 e^2 (1-e) + e^3 = 0.00725
    assert _binomial_ok(wrong, 4000, 3 * 0.05**2 * 0.95 + 0.05**3)
    with pytest.raises(ValueError, match="odd"):
        s.majority_readout(2)
    with pytest.raises(ValueError, match="readout_error"):
        QndModel(readout_error=0.7)


def test_flux_qubit_ground_state_steps_across_the_degeneracy_point() -> None:
    # far below Phi0/2 one circulating current (|1>), far above the other (|0>), half-half at it
    assert flux_qubit_angle(-0.3) == pytest.approx(math.pi, abs=0.01)
    assert flux_qubit_angle(0.3) == pytest.approx(0.0, abs=0.01)
    assert flux_qubit_angle(0.0) == pytest.approx(math.pi / 2)
    width = 6.62607015e-34 * 5e9 / (2 * 300e-9 * 2.067833848e-15)  # Delta / (2 I_p Phi0)
    assert math.sin(flux_qubit_angle(width) / 2) ** 2 == pytest.approx((1 - 1 / math.sqrt(2)) / 2)
    s = SensingQCU(np.random.default_rng(10), model=QndModel(readout_error=0.0, flip=0.0))
    ones = 0
    for _ in range(2000):
        s.sense(flux_qubit_angle(-width))  # P(|1>) = (1 + 1/sqrt 2) / 2 = 0.854
        ones += s.qnd_readout()
    assert _binomial_ok(ones, 2000, (1 + 1 / math.sqrt(2)) / 2)


def test_mqcu_reports_a_flag_through_repeated_qnd_readouts() -> None:
    mqcu = MQCU(4, np.random.default_rng(11))
    bits = [mqcu.report_flag(flag)[0] for flag in [True, False] * 200]
    wrong = sum(b != f for b, f in zip(bits, [1, 0] * 200))
    assert mqcu.sensing.readouts == 1200
    assert wrong <= 5  # P(majority wrong) ~ 3e-4 per report with the default model: 0.12 expected
    assert mqcu.sensing.pairs == 800


def test_the_verdict_stays_in_the_sensing_qcus_probe_and_a_repeated_readout_agrees() -> None:
    """report_flag sends a copy (the ancilla) over the bus and keeps the probe: read again,
    by QND readouts, the probe gives the verdict every time, and the communication QCU
    holds the same bit."""
    ideal = QndModel(readout_error=0.0, flip=0.0)
    mqcu = MQCU(4, np.random.default_rng(12))
    mqcu.sensing.model = ideal
    for flag in (True, False, True):
        bit, report = mqcu.report_flag(flag)
        assert bit == int(flag) and report.fidelity == pytest.approx(1.0)
        assert mqcu.communication.register.probabilities([0])[int(flag)] == pytest.approx(1.0)
        probe = mqcu.sensing.register.probabilities([0])
        assert probe[int(flag)] == pytest.approx(1.0)  # still in the sensing QCU, unchanged
        assert [mqcu.sensing.qnd_readout() for _ in range(20)] == [int(flag)] * 20
        assert mqcu.sensing.register.probabilities([0])[int(flag)] == pytest.approx(1.0)


def test_a_readout_that_is_not_qnd_disturbs_the_verdict() -> None:
    """The same verdict read by a demolition readout (the probe measured and absorbed) is
    gone: the next readout says 0 for a 1. Read in the X basis, which does not commute with
    the Z it is kept in, the next Z readout is a coin (1/2 agree; 4 sd margin over 400)."""
    s = SensingQCU(np.random.default_rng(8), model=QndModel(readout_error=0.0, flip=0.0))
    s.encode(True)
    assert s.demolition_readout() == 1
    assert s.qnd_readout() == 0 and s.register.probabilities([0])[0] == pytest.approx(1.0)
    agree = 0
    for _ in range(400):
        s.encode(True)
        s.x_readout()
        agree += s.qnd_readout() == 1
    assert _binomial_ok(agree, 400, 0.5)
    for _ in range(50):  # and the QND readout, for contrast, never disturbs it
        s.encode(True)
        assert [s.qnd_readout() for _ in range(3)] == [1, 1, 1]
