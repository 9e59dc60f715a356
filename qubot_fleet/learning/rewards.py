"""The rewards every learner sees, in one place.

Why these numbers: the paper gives no rewards, only the task ("move from S to G with
minimized cost").  A step cost makes the shortest route the best one for every
algorithm alike; the goal bonus makes values near the goal positive, which the QRL
amplitude rule needs (it multiplies the chosen amplitude by exp(lambda (r + V(s'))),
so only positive r + V(s') reinforces an action).  A blocked move costs the same as a
step: it is not executed but the step still counts.  The same Rewards go to QRL and to
the classical baselines, so the comparison is like for like.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Rewards", "DEFAULT_REWARDS"]


@dataclass(frozen=True)
class Rewards:
    """goal: reward for the move that enters the goal (the episode ends there).
    step: reward for every other executed move.
    blocked: reward for a move into a wall or off the grid (not executed, still a step).
    """

    goal: float = 100.0
    step: float = -1.0
    blocked: float = -1.0

    def reward(self, moved: bool, reached_goal: bool) -> float:
        if reached_goal:
            return self.goal
        return self.step if moved else self.blocked


DEFAULT_REWARDS = Rewards()
