"""Control: on-line image-Jacobian estimation, the IBVS law (Park & Chung eqs. 10-12) and
the exploratory start-up motions. Pure numpy; no Drake."""

from drake_ibvs.control.exploration import (
    DEFAULT_EXPLORATION_AMPLITUDE,
    ExplorationSchedule,
    Reexploration,
)
from drake_ibvs.control.ibvs_law import (
    DEFAULT_DAMPING,
    DEFAULT_GAIN,
    PUMA560_MAX_JOINT_VELOCITY,
    GainSchedule,
    damped_least_squares,
    damped_pseudo_inverse,
    ibvs_joint_velocity,
    joint_velocity_limits,
    scale_to_limits,
)
from drake_ibvs.control.jacobian_update import (
    DEFAULT_FORGETTING,
    DEFAULT_INITIAL_COVARIANCE,
    DEFAULT_MIN_COVARIANCE,
    DEFAULT_MIN_JOINT_STEP,
    broyden_update,
    rls_update,
)

__all__ = [
    "DEFAULT_DAMPING",
    "DEFAULT_EXPLORATION_AMPLITUDE",
    "DEFAULT_FORGETTING",
    "DEFAULT_GAIN",
    "GainSchedule",
    "DEFAULT_INITIAL_COVARIANCE",
    "DEFAULT_MIN_COVARIANCE",
    "DEFAULT_MIN_JOINT_STEP",
    "PUMA560_MAX_JOINT_VELOCITY",
    "ExplorationSchedule",
    "Reexploration",
    "broyden_update",
    "damped_least_squares",
    "damped_pseudo_inverse",
    "ibvs_joint_velocity",
    "joint_velocity_limits",
    "rls_update",
    "scale_to_limits",
]
