"""The patrol experiment: probability of detection against dipole moment and depth,
SquidSensor against QuantumWellHallSensor, at a fixed false-alarm rate (paper Sec. 4).

Why simulate surveys in batches instead of running qubots: a point needs hundreds of
surveyed sites; the sensor models are batched (robot.sensors, one row per site) and
every site's readings go through the survey's own background fit and threshold
(robot.background), so this is the qubot's code path without the mesh.  The plan and
the hypotheses are in docs/robot.md ("The patrol experiment"), written before the run.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from qubot_fleet.progress import Progress
from qubot_fleet.robot.background import fit_background, threshold_sigma
from qubot_fleet.robot.sensors import make_sensor
from qubot_fleet.robot.tasks.survey import SECONDS_PER_MOVE
from qubot_fleet.stats import clopper_pearson, wilson
from qubot_fleet.tasks.params import SurveyParams
from qubot_fleet.world.field import EARTH_FIELD_T, dipole_field

__all__ = [
    "DEFAULT_TILT_DEG",
    "M90",
    "PRESETS",
    "SENSORS",
    "Clean",
    "PatrolConfig",
    "PatrolResult",
    "Point",
    "run_patrol",
    "with_overrides",
]

SENSORS = ("squid", "hall")


@dataclass(frozen=True)
class PatrolConfig:
    side: int = 12  # cells per side of the surveyed square (1 m cells)
    seconds_per_cell: float = SECONDS_PER_MOVE  # the survey's pace
    depths_m: tuple[float, ...] = (1.0,)
    moments: int = 9  # grid points per (sensor, depth, tilt), over ``decades`` decades
    decades: float = 2.0
    sites: int = 200  # planted sites per point
    clean_sites: int = 2000  # clean sites per sensor at the default tilt
    sweep_clean_sites: int = 1000  # clean sites per sensor at each other tilt
    tilts_deg: tuple[float, ...] = ()  # tilt sweep at depth 1 m (the default tilt is 0.1)
    false_alarm: float = SurveyParams.model_fields["false_alarm"].default  # the survey's default
    target_pd: float = 0.9
    gradient_t_per_m: float = 5e-9  # site gradients uniform in +- this, per component
    seed: int = 0


PRESETS = {
    "quick": PatrolConfig(),
    "full": PatrolConfig(
        depths_m=(0.5, 1.0, 2.0, 4.0), moments=17, sites=400, clean_sites=10_000, tilts_deg=(0.0, 0.01, 1.0)
    ),
}
DEFAULT_TILT_DEG = 0.1


@dataclass(frozen=True)
class Point:
    sensor: str
    depth_m: float
    tilt_deg: float
    moment_am2: float
    sites: int
    detected: int
    pd: float
    lo: float
    hi: float
    sigma_t: float  # median learned noise of a reading
    threshold: float  # median threshold (sigma)


@dataclass(frozen=True)
class Clean:
    sensor: str
    tilt_deg: float
    sites: int
    alarms: int
    pfa: float
    lo: float
    hi: float
    sigma_t: float
    threshold: float


@dataclass(frozen=True)
class M90:
    sensor: str
    depth_m: float
    tilt_deg: float
    m90: float | None  # None: not reached on the grid (see ``above``)
    lo: float | None
    hi: float | None
    above: bool  # P_d < target at every moment of the grid


@dataclass
class PatrolResult:
    config: PatrolConfig
    points: list[Point] = field(default_factory=list)
    clean: list[Clean] = field(default_factory=list)
    m90s: list[M90] = field(default_factory=list)
    roc: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # at d = 1 m, default tilt
    seconds: float = 0.0

    def m90(self, sensor: str, depth_m: float, tilt_deg: float = DEFAULT_TILT_DEG) -> M90:
        return next(m for m in self.m90s if (m.sensor, m.depth_m, m.tilt_deg) == (sensor, depth_m, tilt_deg))


# -- one batch of surveyed sites ------------------------------------------------------------
def _lane(side: int) -> np.ndarray:
    """(n, 2) x, y in metres of the boustrophedon over a side x side square of 1 m cells."""
    return np.array([[c if r % 2 == 0 else side - 1 - c, r] for r in range(side) for c in range(side)], dtype=float)


def _geometry(cfg: PatrolConfig, depth: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Planted dipoles: (sites, 3) positions in the central half, (sites, 3) unit directions."""
    lo, hi = cfg.side / 4 - 0.5, 3 * cfg.side / 4 - 0.5
    pos = np.column_stack([rng.uniform(lo, hi, cfg.sites), rng.uniform(lo, hi, cfg.sites), np.full(cfg.sites, depth)])
    d = rng.normal(size=(cfg.sites, 3))
    return pos, d / np.linalg.norm(d, axis=1, keepdims=True)


def _survey(
    cfg: PatrolConfig,
    sensor: str,
    tilt_deg: float,
    sites: int,
    rng: np.random.Generator,
    source: np.ndarray | None = None,
    moment: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Survey ``sites`` sites; returns z (sites, n), thresholds (sites,), learned sigma (sites,)."""
    xy = _lane(cfg.side)
    n = xy.shape[0]
    grad = rng.uniform(-cfg.gradient_t_per_m, cfg.gradient_t_per_m, size=(sites, 3, 2))
    b = np.asarray(EARTH_FIELD_T) + np.einsum("skj,nj->snk", grad, xy - xy.mean(axis=0))
    if source is not None and moment is not None:
        pts = np.column_stack([xy, np.zeros(n)])
        b = b + dipole_field(pts[None, :, :], source[:, None, :], moment[:, None, :])
    dev = make_sensor(sensor, rng, batch=sites, tilt_rms_rad=math.radians(tilt_deg))
    reads = np.stack([dev.read_vectors(b[:, i, :], cfg.seconds_per_cell).field_t for i in range(n)], axis=1)
    times = np.arange(n) * cfg.seconds_per_cell
    z = np.empty((sites, n))
    k = np.empty(sites)
    sig = np.empty(sites)
    cache: dict[int, float] = {}
    for j in range(sites):
        fit = fit_background(xy, times, reads[j])
        z[j] = fit.z
        if fit.dof not in cache:
            cache[fit.dof] = threshold_sigma(cfg.false_alarm, n, fit.dof)
        k[j], sig[j] = cache[fit.dof], fit.sigma_t
    return z, k, sig


def _near(cfg: PatrolConfig, source: np.ndarray) -> np.ndarray:
    """(sites, n) readings within max(1.5 m, depth) horizontally of each site's dipole."""
    xy = _lane(cfg.side)
    dist = np.linalg.norm(xy[None, :, :] - source[:, None, :2], axis=2)
    return dist <= np.maximum(1.5, source[:, 2:3])


def _m90(ms: list[float], curve: list[float], target: float) -> float | None:
    """Smallest m where the curve (in log m, linear between points) first reaches target."""
    for i, p in enumerate(curve):
        if p >= target:
            if i == 0:
                return ms[0]
            p0, lm0, lm1 = curve[i - 1], math.log(ms[i - 1]), math.log(ms[i])
            return math.exp(lm0 + (target - p0) / (p - p0) * (lm1 - lm0))
    return None


# -- the experiment --------------------------------------------------------------------


def _plan(cfg: PatrolConfig) -> list[tuple[str, float, float]]:
    """(sensor, depth, tilt) configurations: every depth at the default tilt, then the sweep."""
    runs = [(s, d, DEFAULT_TILT_DEG) for s in SENSORS for d in cfg.depths_m]
    return runs + [(s, 1.0, t) for s in SENSORS for t in cfg.tilts_deg if t != DEFAULT_TILT_DEG]


def run_patrol(cfg: PatrolConfig, progress: Progress | None = None) -> PatrolResult:
    """Run every point of ``cfg``; deterministic in ``cfg.seed``."""
    if cfg.sites < 1 or cfg.clean_sites < 1 or cfg.moments < 2 or cfg.side < 4:
        raise ValueError("need sites >= 1, clean_sites >= 1, moments >= 2 and side >= 4")
    started = time.monotonic()
    out = PatrolResult(cfg)
    runs = _plan(cfg)
    tilts = sorted({t for _, _, t in runs})
    total = len(SENSORS) * len(tilts) + len(runs) * cfg.moments
    done = 0
    clean_max: dict[tuple[str, float], np.ndarray] = {}
    for s_i, sensor in enumerate(SENSORS):
        if progress:
            progress(text=f"clean sites, {sensor}")
        for t_i, tilt in enumerate(tilts):
            n = cfg.clean_sites if tilt == DEFAULT_TILT_DEG else cfg.sweep_clean_sites
            rng = np.random.default_rng([cfg.seed, 1, s_i, t_i])
            z, k, sig = _survey(cfg, sensor, tilt, n, rng)
            top = np.abs(z).max(axis=1)
            alarms = int((top > k).sum())
            clean_max[(sensor, tilt)] = top
            lo, hi = clopper_pearson(alarms, n)
            out.clean.append(
                Clean(sensor, tilt, n, alarms, alarms / n, lo, hi, float(np.median(sig)), float(np.median(k)))
            )
            done += 1
            if progress:
                progress(done, total)
    for sensor, depth, tilt in runs:
        s_i, d_i = SENSORS.index(sensor), cfg.depths_m.index(depth) if depth in cfg.depths_m else 99
        base = next(c for c in out.clean if (c.sensor, c.tilt_deg) == (sensor, tilt))
        if progress:
            progress(text=f"{sensor}, depth {depth:g} m, tilt {tilt:g} deg: {cfg.moments} moments x {cfg.sites} sites")
        # grid centre: the moment whose on-top field is (k + 1.3) learned sigma (1e-7 m / d^3)
        centre = (base.threshold + 1.3) * base.sigma_t * depth**3 / 1e-7
        grid = centre * 10.0 ** np.linspace(-cfg.decades / 2, cfg.decades / 2, cfg.moments)
        pds: list[float] = []
        los: list[float] = []
        his: list[float] = []
        for m_i, m in enumerate(grid):
            src, direction = _geometry(cfg, depth, np.random.default_rng([cfg.seed, 2, d_i, m_i]))
            rng = np.random.default_rng([cfg.seed, 3, s_i, d_i, m_i, int(round(tilt * 1000))])
            z, k, sig = _survey(cfg, sensor, tilt, cfg.sites, rng, src, direction * m)
            local = np.where(_near(cfg, src), np.abs(z), 0.0).max(axis=1)
            hits = int((local > k).sum())
            lo, hi = wilson(hits, cfg.sites)
            pt = Point(
                sensor, depth, tilt, float(m), cfg.sites, hits, hits / cfg.sites, lo, hi,
                float(np.median(sig)), float(np.median(k)),
            )  # fmt: skip
            out.points.append(pt)
            pds.append(pt.pd)
            los.append(lo)
            his.append(hi)
            if depth == 1.0 and tilt == DEFAULT_TILT_DEG:
                out.roc.setdefault(sensor, {})[f"{m:.4g}"] = local
            done += 1
            if progress:
                progress(done, total)
        ms = [float(m) for m in grid]
        m90 = _m90(ms, pds, cfg.target_pd)
        out.m90s.append(
            M90(sensor, depth, tilt, m90, _m90(ms, his, cfg.target_pd), _m90(ms, los, cfg.target_pd), m90 is None)
        )
    for sensor in SENSORS:
        if (sensor, DEFAULT_TILT_DEG) in clean_max:
            out.roc.setdefault(sensor, {})["clean"] = clean_max[(sensor, DEFAULT_TILT_DEG)]
    out.seconds = time.monotonic() - started
    return out


def with_overrides(preset: str, **changes: object) -> PatrolConfig:
    """A preset with some fields changed (the command's flags)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    return replace(PRESETS[preset], **{k: v for k, v in changes.items() if v is not None})  # type: ignore[arg-type]
