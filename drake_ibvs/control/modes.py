"""The servo's named choices, each defined once: references, Jacobian sources, view uses.

Scenarios, the command line, the comparison and the systems all take their allowed values
from here.
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = [
    "ESTIMATOR_METHODS",
    "JACOBIAN_POLICIES",
    "EXPLORATION_VIEW_USES",
    "JACOBIANS",
    "REFERENCES",
    "TRUE_JACOBIANS",
    "EstimatorMethod",
    "ExplorationViewUse",
    "JacobianName",
    "Reference",
]

#: "planned": the paper's straight-path image trajectories; "direct": s* = the goal image
#: (plain IBVS).
Reference = Literal["planned", "direct"]
#: The on-line estimates of J (``BroydenJacobianEstimator``).
EstimatorMethod = Literal["broyden", "rls"]
#: Every Jacobian a run can use: an on-line estimate or a labelled ground-truth baseline.
JacobianName = Literal["broyden", "rls", "true", "true-desired", "true-mean"]
#: What the planner does with the exploration views: fix F and the plane at infinity, or F only.
ExplorationViewUse = Literal["extra_poses", "calibration"]

REFERENCES: tuple[str, ...] = get_args(Reference)
ESTIMATOR_METHODS: tuple[str, ...] = get_args(EstimatorMethod)
JACOBIANS: tuple[str, ...] = get_args(JacobianName)
EXPLORATION_VIEW_USES: tuple[str, ...] = get_args(ExplorationViewUse)
#: The ground-truth baselines and where each takes J (``TrueImageJacobian``'s ``at``): at the
#: current q, at the goal held constant (conventional IBVS), or their mean.
TRUE_JACOBIANS: dict[str, str] = {"true": "current", "true-desired": "desired", "true-mean": "mean"}
#: Where ``TrueImageJacobian`` takes J.
JACOBIAN_POLICIES: tuple[str, ...] = tuple(TRUE_JACOBIANS.values())
