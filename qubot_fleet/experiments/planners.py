"""Every planner the traffic studies compare: the reference planners and the fleet's rules.

Why here: the reference planners live in traffic/ (pure), the fleet's rules need real
qubot runtimes (robot/), and only a layer above both can name them side by side.
"""

from __future__ import annotations

from qubot_fleet.robot.crowd import CrowdPlanner
from qubot_fleet.traffic.planners import PLANNER_HELP, STEP_PLANNERS
from qubot_fleet.traffic.stepping import PlannerFactory

__all__ = ["ALL_PLANNERS", "ALL_PLANNER_HELP"]

ALL_PLANNERS: dict[str, PlannerFactory] = {**STEP_PLANNERS, "fleet-rules": CrowdPlanner}
ALL_PLANNER_HELP: dict[str, str] = {
    **PLANNER_HELP,
    "fleet-rules": "the fleet's own rules in one process: real qubot runtimes, MQCU decisions, the traffic schedule",
}
