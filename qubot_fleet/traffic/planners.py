"""The step planners by name: what `bench traffic` and the one-shot study can run.

Each entry is a factory ``(floor, seed) -> StepPlanner`` (traffic.stepping has the
protocol). A new planner, the fleet's own traffic rules among them, is one more entry.
"""

from __future__ import annotations

from qubot_fleet.traffic.floor import Floor
from qubot_fleet.traffic.independent import IndependentPlanner
from qubot_fleet.traffic.pibt import PIBTPlanner
from qubot_fleet.traffic.stepping import PlannerFactory, StepPlanner
from qubot_fleet.traffic.windowed import WindowedPlanner

__all__ = ["PLANNER_HELP", "STEP_PLANNERS", "make_planner"]


def _rhcr_gap(floor: Floor, seed: int) -> StepPlanner:
    return WindowedPlanner(floor, seed, following=False)


STEP_PLANNERS: dict[str, PlannerFactory] = {
    "independent": IndependentPlanner,
    "rhcr": WindowedPlanner,
    "rhcr-gap": _rhcr_gap,
    "pibt": PIBTPlanner,
}

PLANNER_HELP = {
    "independent": "each agent on its own shortest path, no traffic rules (the throughput ceiling)",
    "rhcr": "windowed prioritized planning (RHCR: plan 10 ticks ahead, replan every 5)",
    "rhcr-gap": "RHCR without following: a one-tick gap between a cell's holders, the fleet's rule",
    "pibt": "priority inheritance with backtracking (Okumura 2019)",
}


def make_planner(name: str, floor: Floor, seed: int) -> StepPlanner:
    try:
        factory = STEP_PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; known: {', '.join(STEP_PLANNERS)}") from None
    return factory(floor, seed)
