"""The uncalibrated projective planner: pure numpy / SciPy / OpenCV, no Drake."""

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.planner import ESTIMATORS, PlanResult, plan_trajectory

__all__ = ["ESTIMATORS", "DrakeIbvsError", "PlanResult", "plan_trajectory"]
