"""The QRL study's configuration: the algorithms, the alpha grid, each algorithm's
exploration parameter and its sweep, and the presets (docs/learning.md's plan).

Why a module of its own: these are the plan's facts; the runner, the report, the
command and the tests read them from here, and nothing else defines them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from qubot_fleet.experiments.errors import BadValue
from qubot_fleet.learning.base import parse_algorithm
from qubot_fleet.learning.train import DEFAULT_MAX_STEPS
from qubot_fleet.world.catalog import resolve_world
from qubot_fleet.world.rewards import DEFAULT_REWARDS, Rewards

__all__ = [
    "CLASSICAL",
    "EXPLORATION",
    "PRESETS",
    "STUDY_ALGORITHMS",
    "STUDY_ALPHAS",
    "StudyConfig",
    "with_overrides",
]

STUDY_ALGORITHMS: tuple[str, ...] = (
    "qrl",
    "qrl-grover",
    "qrl-grover-aa",
    "q-learning",
    "q-learning-softmax",
    "sarsa",
    "sarsa-softmax",
)
CLASSICAL: tuple[str, ...] = ("q-learning", "q-learning-softmax", "sarsa", "sarsa-softmax")
STUDY_ALPHAS: tuple[float, ...] = (0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
# Each algorithm's exploration parameter and the five values swept (docs/learning.md).
EXPLORATION: dict[str, tuple[str, tuple[float, ...]]] = {
    "qrl": ("lam", (0.1, 0.3, 1.0, 3.0, 10.0)),
    "qrl-grover": ("k", (0.01, 0.02, 0.05, 0.1, 0.3)),
    "qrl-grover-aa": ("k", (0.05, 0.1, 0.25, 0.5, 1.0)),
    "q-learning": ("epsilon", (0.01, 0.05, 0.1, 0.2, 0.3)),
    "sarsa": ("epsilon", (0.01, 0.05, 0.1, 0.2, 0.3)),
    "q-learning-softmax": ("tau", (0.5, 1.0, 2.0, 5.0, 10.0)),
    "sarsa-softmax": ("tau", (0.5, 1.0, 2.0, 5.0, 10.0)),
}
_QUICK_EXPLORATION = {
    "qrl": (0.3, 1.0),
    "qrl-grover": (0.05, 0.1),
    "qrl-grover-aa": (0.1, 0.25),
    "q-learning": (0.05, 0.1),
    "sarsa": (0.05, 0.1),
    "q-learning-softmax": (1.0, 2.0),
    "sarsa-softmax": (1.0, 2.0),
}


@dataclass(frozen=True)
class StudyConfig:
    """Everything the study's numbers depend on; the presets are instances of it."""

    algorithms: tuple[str, ...] = STUDY_ALGORITHMS
    worlds: tuple[str, ...] = ("rooms_with_corridor", "four_rooms", "two_routes", "maze-6x6-1")
    slips: tuple[float, ...] = (0.0, 0.1, 0.2)
    alphas: tuple[float, ...] = STUDY_ALPHAS
    seeds: int = 20
    seed0: int = 0  # study seeds seed0 .. seed0 + seeds - 1 (a timing pilot uses others)
    tuning_seed0: int = 1000
    episodes: int = 2000
    max_steps: int = DEFAULT_MAX_STEPS
    max_moves: int | None = 400_000
    window: int = 200
    tail: int = 100
    tune: bool = True
    exploration: dict[str, tuple[float, ...]] = field(
        default_factory=lambda: {a: v for a, (_, v) in EXPLORATION.items()}
    )
    tuning_world: str = "rooms_with_corridor"
    check_world: str = "rooms_with_corridor"
    check_slips: tuple[float, ...] = (0.0, 0.2)
    check_alphas: tuple[float, ...] = (0.1, 0.5)
    pilot_seed0: int = 2000  # the early-stop pilot's seeds: neither study nor tuning seeds
    pilot_seeds: int = 10
    coop_sizes: tuple[int, ...] = (1, 2, 4, 8)
    coop_algorithms: tuple[str, ...] = ("qrl", "q-learning", "q-learning-softmax")
    coop_world: str = "rooms_with_corridor"
    sync_every: int = 5
    resamples: int = 2000
    rewards: Rewards = DEFAULT_REWARDS

    @property
    def min_converged(self) -> int:
        """Seeds a cell needs to count as reliable: 15 of 20, scaled (ceil 3/4)."""
        return math.ceil(0.75 * self.seeds)

    def check(self) -> StudyConfig:
        """Validate (a ValueError names the problem); resolves every world once."""
        for name in self.algorithms:
            parse_algorithm(name)
            if name not in EXPLORATION:
                raise ValueError(f"{name!r} is not a study algorithm; expected one of {', '.join(STUDY_ALGORITHMS)}")
        for w in {*self.worlds, self.tuning_world, self.coop_world}:
            resolve_world(w)
        if not self.worlds or not self.algorithms or not self.alphas or not self.slips:
            raise ValueError("the study needs at least one world, algorithm, alpha and slip")
        if any(not 0 < a <= 1 for a in self.alphas):
            raise BadValue("alphas", f"every alpha must be in (0, 1], got {self.alphas}")
        if any(not 0 <= p <= 1 for p in self.slips):
            raise BadValue("slips", f"every slip must be in [0, 1], got {self.slips}")
        if self.pilot_seeds < 0:
            raise BadValue("pilot_seeds", "must be >= 0 (0: no pilot, early stop for every rule)")
        for name in ("seeds", "episodes", "window", "sync_every"):
            if getattr(self, name) < 1:
                raise BadValue(name, f"must be >= 1, got {getattr(self, name)}")
        if any(n < 1 for n in self.coop_sizes):
            raise BadValue("coop_sizes", f"fleet sizes must be >= 1, got {self.coop_sizes}")
        return self


PRESETS: dict[str, StudyConfig] = {
    "paper-study": StudyConfig(),
    "quick": StudyConfig(
        worlds=("two_routes",),
        slips=(0.0, 0.1),
        alphas=(0.2, 0.5),
        seeds=5,
        episodes=300,
        max_moves=30_000,
        window=30,
        tail=30,
        exploration=dict(_QUICK_EXPLORATION),
        tuning_world="two_routes",
        check_world="two_routes",
        check_slips=(0.0,),
        check_alphas=(0.5,),
        pilot_seeds=5,
        coop_sizes=(1, 2),
        coop_algorithms=("qrl", "q-learning"),
        coop_world="two_routes",
        resamples=500,
    ),
}


def with_overrides(base: StudyConfig, **overrides) -> StudyConfig:
    """The preset with the options a user gave (None means: keep the preset's)."""
    return replace(base, **{k: v for k, v in overrides.items() if v is not None})
