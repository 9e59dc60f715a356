"""The survey's learned background: its arithmetic, its bias on a known field, and the
false-alarm rate of the threshold it sets, with the real sensor models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qubot_fleet.robot.anomaly import assess
from qubot_fleet.robot.background import fit_background, threshold_sigma
from qubot_fleet.robot.sensors import SensorSample, make_sensor
from qubot_fleet.stats import student_t_isf, student_t_sf
from qubot_fleet.world.field import Dipole, MagneticField

SIDE = 8
LANE = [(r, c if r % 2 == 0 else SIDE - 1 - c) for r in range(SIDE) for c in range(SIDE)]  # boustrophedon
XY = np.array([[c, r] for r, c in LANE], dtype=float)  # 1 m cells
TIMES = np.arange(len(LANE)) * 2.0  # 2 s per cell


def _readings(name: str, field: MagneticField, sites: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(sites, cells) field readings along LANE, one seeded sensor per site; and its offsets."""
    sensor = make_sensor(name, np.random.default_rng(seed), batch=sites)
    b = np.array([field.field_at(c) for c in LANE])
    out = np.stack([sensor.read_vectors(np.broadcast_to(b[i], (sites, 3)), 2.0).field_t for i in range(len(LANE))], 1)
    return out, np.asarray(getattr(sensor, "offset_t", np.zeros(sites)))


def test_student_t_matches_textbook_quantiles() -> None:
    # two-sided table values (e.g. any statistics text): t_{0.975,10}, t_{0.995,5}, t_{0.95,1}
    assert student_t_isf(0.025, 10) == pytest.approx(2.228, abs=1e-3)
    assert student_t_isf(0.005, 5) == pytest.approx(4.032, abs=1e-3)
    assert student_t_isf(0.05, 1) == pytest.approx(6.314, abs=1e-3)
    assert student_t_isf(0.025, 1e7) == pytest.approx(1.95996, abs=1e-4)  # the normal limit
    assert student_t_sf(0.0, 3) == pytest.approx(0.5)
    assert student_t_sf(1.0, 1) == pytest.approx(0.25)  # Cauchy: atan(1)/pi from the top
    # the threshold grows with the number of readings and shrinks with the degrees of freedom
    assert threshold_sigma(1e-3, 1000, 100) > threshold_sigma(1e-3, 100, 100) > threshold_sigma(1e-3, 100, 10_000)


def test_noise_free_plane_and_drift_are_recovered_and_an_outlier_is_clipped() -> None:
    b0, gx, gy = 44e-6, 3e-9, -2e-9
    rng = np.random.default_rng(0)
    b = b0 + gx * (XY[:, 0] - XY[:, 0].mean()) + gy * (XY[:, 1] - XY[:, 1].mean()) + rng.normal(0, 1e-12, len(LANE))
    b[20] += 1e-6  # a strong anomaly on one cell: 1e6 sigma
    fit = fit_background(XY, TIMES, b)
    assert fit.terms == ("b0", "gx", "gy", "d1", "d2")
    assert fit.coef[0] == pytest.approx(b0, abs=1e-12)
    assert fit.coef[1] == pytest.approx(gx, abs=1e-12) and fit.coef[2] == pytest.approx(gy, abs=1e-12)
    assert not fit.kept[20] and fit.kept.sum() >= len(LANE) - 2  # clipped; the rest kept
    assert fit.z[20] > 1e5 and fit.sigma_t == pytest.approx(1e-12, rel=0.3)
    # a line survey: the column of x is constant and drops out; the fit still works
    line = fit_background(XY[:8] * [0, 1], TIMES[:8], b[:8])
    assert line.dof >= 3 and np.all(np.isfinite(line.z))
    with pytest.raises(ValueError, match="at least"):
        fit_background(XY[:3], TIMES[:3], b[:3])


@pytest.mark.parametrize("name", ["squid", "hall"])
def test_background_estimate_is_unbiased_on_a_known_clean_field(name: str) -> None:
    field = MagneticField()
    sites = 300
    reads, offsets = _readings(name, field, sites, seed=1)
    truth = np.array([field.background_at(c)[2] for c in LANE])
    err = np.array([fit_background(XY, TIMES, reads[j]).background_t - truth - offsets[j] for j in range(sites)])
    sigma = float(np.median([fit_background(XY, TIMES, reads[j]).sigma_t for j in range(20)]))
    se = err.std(axis=0) / math.sqrt(sites)
    # unbiased at every cell: |mean error| within 4 standard errors (64 cells: p ~ 0.4%)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * se)
    # and the learned background is well inside one reading's noise (rms error / sigma)
    assert math.sqrt(float(np.mean(err**2))) < (0.35 if name == "squid" else 0.7) * sigma


def test_background_bias_under_an_anomaly_is_bounded() -> None:
    # a dipole between cells, 1 m deep: 4 A m^2 peaks ~11 sigma for the SQUID (the detection
    # regime), 200 A m^2 ~1000 sigma (its 1/r^3 tails reach across the survey)
    sites = 300
    truth = np.array([MagneticField().background_at(c)[2] for c in LANE])
    at = LANE.index((4, 3))
    for moment, bound in ((4.0, 0.3), (200.0, 3.0)):
        field = MagneticField(dipoles=(Dipole((3.6, 3.3), (0.0, 0.0, moment), 1.0),))
        reads, _ = _readings("squid", field, sites, seed=2)
        fits = [fit_background(XY, TIMES, reads[j]) for j in range(sites)]
        bias = float(np.mean([f.background_t[at] - truth[at] for f in fits]))
        sigma = float(np.median([f.sigma_t for f in fits]))
        assert abs(bias) < bound * sigma, (moment, bias / sigma)
        assert float(np.median([f.z[at] for f in fits])) > 8.0  # and the anomaly stands out


@pytest.mark.parametrize("name", ["squid", "hall"])
def test_threshold_fires_at_the_stated_false_alarm_rate(name: str) -> None:
    # clean surveys through the survey's own path (SensorSamples -> assess); P_fa = 0.05
    # per survey so the count is large: 1500 surveys, expected 75, binomial sd 8.4;
    # bound +-4 sd (a threshold off by 3% in sigma would move the count by ~30%)
    field = MagneticField()
    sites, p_fa = 1500, 0.05
    reads, _ = _readings(name, field, sites, seed=3)
    alarms = 0
    for j in range(sites):
        samples = [SensorSample(name, c, 0.0, "V", float(reads[j, i]), 1e-9) for i, c in enumerate(LANE)]
        verdict = assess(samples, TIMES.tolist(), 1.0, false_alarm=p_fa)
        alarms += any(r.flagged for r in verdict.residuals)
    sd = math.sqrt(sites * p_fa * (1 - p_fa))
    assert abs(alarms - sites * p_fa) < 4 * sd, alarms
