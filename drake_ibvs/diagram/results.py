"""What a run returns: the summary (its JSON keys, exactly :data:`SUMMARY_KEYS`) and the logs.

See :mod:`drake_ibvs.diagram.simulate` for what each key means.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

__all__ = ["SUMMARY_KEYS", "SimulationLogs", "SimulationSummary"]

#: The keys of :meth:`SimulationSummary.to_dict`, in order.
SUMMARY_KEYS = (
    "converged",
    "fov_exit",
    "final_image_error_px",
    "final_joint_error_rad",
    "max_path_deviation_mm",
    "sim_time_s",
    "wall_time_s",
    "status",
    "reason",
)


@dataclasses.dataclass
class SimulationLogs:
    """What the loggers recorded (camera period), plus the plan, for analysis and plots.

    Attributes:
        times: (K,) s.
        features: (K, 4M) measured s (px, NaN where not seen); the sample shown at time t was
            taken one period earlier (the feature systems' state output).
        reference: (K, 4M) s*(t) (px; NaN before the servo starts).
        q: (K, 6) joint positions (rad).
        goal_features: (4M,) the goal image.
        planned_path: (P, 4M) the planned image path (dense table), or None ("direct").
        knot_positions: (K, 3) world knot-LED positions from the model at the logged q (m).
        servo_start: the planner's t0 (s), or None if the servo never started.
    """

    times: np.ndarray
    features: np.ndarray
    reference: np.ndarray
    q: np.ndarray
    goal_features: np.ndarray
    planned_path: np.ndarray | None
    knot_positions: np.ndarray
    servo_start: float | None


@dataclasses.dataclass
class SimulationSummary:
    """The result of :func:`simulate`; :meth:`to_dict` has exactly :data:`SUMMARY_KEYS`.

    ``details`` (stop reason, options, plan facts) and ``logs`` are extras for callers; they
    are not part of the summary JSON.
    """

    converged: bool
    fov_exit: bool
    final_image_error_px: float
    final_joint_error_rad: float
    max_path_deviation_mm: float
    sim_time_s: float
    wall_time_s: float
    status: str = "timeout"
    reason: str = ""
    details: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)
    logs: SimulationLogs | None = dataclasses.field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """The summary as JSON-ready values (NaN becomes None)."""
        out: dict = {}
        for key in SUMMARY_KEYS:
            value = getattr(self, key)
            if isinstance(value, bool | np.bool_):
                out[key] = bool(value)
            elif isinstance(value, str):
                out[key] = value
            else:
                value = float(value)
                out[key] = value if np.isfinite(value) else None
        return out

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text."""
        return json.dumps(self.to_dict(), indent=2)
