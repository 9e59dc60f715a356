"""Anomaly detection against the background a survey learns from its own readings.

Changed with issue 18: the background is no longer subtracted as known (so the old
"1e9 sigma" detections are gone), the threshold comes from a false-alarm rate per
survey instead of a fixed 5 sigma, and the sensors carry 1/f, tilt and drift noise.
"""

from __future__ import annotations

import math

import numpy as np

from qubot_fleet.robot.anomaly import Residual, assess, detect
from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.runtime import QubotRuntime
from qubot_fleet.robot.sensors import QuantumWellHallSensor, SensorSample, SquidSensor
from qubot_fleet.robot.tasks import EXECUTORS
from qubot_fleet.tasks.params import SurveyParams
from qubot_fleet.world.field import Dipole, MagneticField
from qubot_fleet.world.grid import load_world

WORLD = load_world("rooms_with_corridor")
P_FA = SurveyParams.model_fields["false_alarm"].default  # the survey's own, 1e-3


def _survey(
    sensor: SquidSensor | QuantumWellHallSensor, field: MagneticField
) -> tuple[list[SensorSample], list[float]]:
    cells = WORLD.free_cells()
    samples = [sensor.read(field, c, 2.0) for c in cells]
    return samples, [2.0 * i for i in range(len(cells))]


def test_clean_site_raises_no_alarm_and_residuals_are_unit_t() -> None:
    field = MagneticField()
    rng = np.random.default_rng(21)
    for sensor in (SquidSensor(rng), QuantumWellHallSensor(rng)):
        sig = []
        for _ in range(10):  # 10 surveys of ~120 cells each, P_fa 1e-3 per survey
            samples, times = _survey(sensor, field)
            verdict = assess(samples, times, field.cell_size_m, P_FA)
            assert not any(r.flagged for r in verdict.residuals)
            assert detect(verdict.residuals) == []
            assert verdict.fit is not None and 4.0 < verdict.threshold_sigma < 5.5
            sig += [r.sigma for r in verdict.residuals]
        assert 0.9 < float(np.std(sig)) < 1.1  # standardised: the noise model is the threshold's unit


def test_hall_sensor_locates_a_vehicle_sized_dipole() -> None:
    # 100 A m^2 (a car) a metre below cell (8, 3): ~20 uT above it, ~100 sigma for the Hall sensor
    field = MagneticField(dipoles=(Dipole(cell=(8, 3), moment=(0.0, 0.0, 100.0), depth_m=1.0),))
    samples, times = _survey(QuantumWellHallSensor(np.random.default_rng(22)), field)
    found = detect(assess(samples, times, field.cell_size_m, P_FA).residuals)
    assert len(found) == 1
    assert found[0].cell == (8, 3)
    assert found[0].peak_sigma > 20


def test_separate_anomalies_are_reported_separately() -> None:
    def res(cell: tuple[int, int], z: float, k: float = 5.0) -> Residual:
        return Residual(cell, 0.0, z * 1e-9, z, abs(z) > k)

    residuals = [res((0, c), 0.0) for c in range(13)]
    residuals += [res((4, 0), 9.0), res((5, 0), 30.0), res((12, 12), -7.0), res((12, 11), 4.9)]
    found = detect(residuals)
    assert [a.cell for a in found] == [(5, 0), (12, 12)]  # strongest first; 4.9 is below 5
    assert found[0].cells == ((4, 0), (5, 0))


def test_too_few_readings_learn_no_background_and_flag_nothing() -> None:
    sensor = SquidSensor(np.random.default_rng(23))
    field = MagneticField(dipoles=(Dipole(cell=(0, 0), moment=(0.0, 0.0, 100.0), depth_m=1.0),))
    samples = [sensor.read(field, (0, c), 2.0) for c in range(3)]
    verdict = assess(samples, [0.0, 2.0, 4.0], 1.0, P_FA)
    assert verdict.fit is None and math.isinf(verdict.threshold_sigma)
    assert not any(r.flagged for r in verdict.residuals)
    assert verdict.summary()["model"] is None


def test_survey_task_learns_the_background_and_reports_through_the_sensing_qcu() -> None:
    field = MagneticField(dipoles=(Dipole(cell=(2, 12), moment=(0.0, 30.0, 60.0), depth_m=1.5),))
    robot = Qubot(WORLD, (4, 4), seed=24, field=field)
    rt = QubotRuntime("q01", robot, executors={"survey": EXECUTORS["survey"]})
    cells = [(r, 12) for r in range(13)] + [(12, c) for c in range(11, -1, -1)]
    assert rt.assign("s1", SurveyParams(cells=tuple(cells), sensor="squid"), 1).accepted
    events = []
    for _ in range(2000):
        rt.tick()
        events += rt.drain_events()
        if events and events[-1].event in ("completed", "failed"):
            break
    assert events[-1].event == "completed", events[-1].error
    result = events[-1].result
    assert len(result["readings"]) == len(cells)
    assert [tuple(c) for c in result["anomaly_cells"]][:1] in ([(2, 12)], [(1, 12)], [(3, 12)])
    assert result["false_alarm"] == 1e-3 and 3.5 < result["threshold_sigma"] < 6.0
    assert result["background"]["dof"] >= len(cells) - 5 - result["background"]["clipped"]
    # the learned noise is the tilt-limited one, far above the SQUID's own tens of fT
    assert result["noise_t"] > 1e4 * result["noise_nominal_t"]
    # three QND readouts per verdict, and one reread of the probe that kept the last one
    assert (
        result["bus_pairs_used"] == len(result["anomalies"])
        and result["qnd_readouts"] == 3 * len(result["anomalies"]) + 1
    )
    assert result["qnd_verdict"] == {"read": 1, "reread": 1}
