"""Cooperative UGV planner: where the UGV should drive so its UWB range best repairs the
UAV's satellite geometry (paper section 3.3).

Pure functions over numpy arrays.  Entry point: :func:`plan_step` with a frozen
:class:`PlannerConfig`; strategies ``greedy`` (3.3.1), ``regional`` (3.3.2) and ``feasible``
(ours, the default); objectives ``pdop``, ``weighted-pdop``, ``covariance``.
"""

from coopnav_mav.core.planner.config import (
    DEFAULT_SIGMA_URE_M,
    DEFAULT_SIGMA_UWB_M,
    OBJECTIVES,
    PLANNER_STRATEGIES,
    PlannerConfig,
    PlanResult,
)
from coopnav_mav.core.planner.keepout import resolve_keepout
from coopnav_mav.core.planner.motion import constrained_step
from coopnav_mav.core.planner.objective import (
    Objective,
    covariance_trace_after_range,
    make_objective,
)
from coopnav_mav.core.planner.plan import plan_step, plan_steps

__all__ = [
    "DEFAULT_SIGMA_URE_M",
    "DEFAULT_SIGMA_UWB_M",
    "OBJECTIVES",
    "PLANNER_STRATEGIES",
    "Objective",
    "PlanResult",
    "PlannerConfig",
    "constrained_step",
    "covariance_trace_after_range",
    "make_objective",
    "plan_step",
    "plan_steps",
    "resolve_keepout",
]
