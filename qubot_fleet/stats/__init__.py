"""The package's statistics, one owner per formula: the Wilson, Clopper-Pearson and
Student-t intervals, the exact t and normal quantiles, the one bootstrap (percentile,
order statistics), and the studies' significance tests.

A layer of its own below every user (numpy only): the robot's survey threshold needs
the t quantile as much as the experiments and the benches need the intervals.
"""

from qubot_fleet.stats.bootstrap import DEFAULT_BOOTSTRAP, bootstrap_ci, bootstrap_mean, bootstrap_stats
from qubot_fleet.stats.distributions import (
    beta_quantile,
    betainc,
    normal_quantile,
    normal_sf,
    student_t_isf,
    student_t_sf,
    t_quantile,
)
from qubot_fleet.stats.intervals import clopper_pearson, t_halfwidth, wilson
from qubot_fleet.stats.significance import fisher_exact, holm, mann_whitney_u

__all__ = [
    "DEFAULT_BOOTSTRAP",
    "beta_quantile",
    "betainc",
    "bootstrap_ci",
    "bootstrap_mean",
    "bootstrap_stats",
    "clopper_pearson",
    "fisher_exact",
    "holm",
    "mann_whitney_u",
    "normal_quantile",
    "normal_sf",
    "student_t_isf",
    "student_t_sf",
    "t_halfwidth",
    "t_quantile",
    "wilson",
]
