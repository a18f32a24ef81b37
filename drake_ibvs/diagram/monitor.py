"""Field-of-view and convergence checks between camera periods (plain Python, outside the
diagram, so the loop pays for them once per period, not once per plant step).

* **field of view**: the true projections of the LED centres (ground truth, the simulator's
  own judgement, never fed back) must lie in both images. When one leaves, the run stops as
  failed with ``fov_exit`` true, unless the image bounds are ignored (the paper's simulation
  convention): then ``fov_exit`` still reports it and the run goes on;
* **convergence**, once the reference has reached the goal (the end of the planned trajectory;
  for the "direct" reference, the servo start): over the last ``convergence_hold_time``
  seconds, every measured RMS image error |s - s_goal| is below ``convergence_tolerance_px``
  and the mean joint speed |q(t) - q(t - hold)| / hold of every joint is below
  ``convergence_joint_speed``. The *mean* speed, because the instantaneous speed at rest
  carries the servo's response to the pixel noise (with U[-3, 3] px, 0.05-0.2 rad/s on the
  wrist even with the exact Jacobian) while the arm stays put.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from pydrake.multibody.tree import BodyIndex

from drake_ibvs.analysis import metrics
from drake_ibvs.diagram.builder import DiagramHandles
from drake_ibvs.station.feature_source import led_offsets
from drake_ibvs.vision.pinhole import CameraRig

__all__ = ["Monitor"]


class Monitor:
    """Field-of-view and convergence checks between camera periods (module docstring)."""

    def __init__(self, handles: DiagramHandles, context) -> None:
        self._h = handles
        sc = handles.scenario
        self._plant_context = handles.plant.GetMyContextFromRoot(context)
        self._features_context = handles.features.GetMyContextFromRoot(context)
        self._planner_context = handles.planner.GetMyContextFromRoot(context)
        self._features_port = handles.features.GetOutputPort("features")
        body_index, self._p_BL = led_offsets(handles.robot)
        self._body = handles.plant.get_body(BodyIndex(body_index))
        self._rig = CameraRig(handles.cameras)
        self._tolerance = sc.simulation.convergence_tolerance_px
        self._speed = sc.simulation.convergence_joint_speed
        self._hold = sc.simulation.convergence_hold_time
        self._window: deque[tuple[float, float, np.ndarray]] = deque()
        self.fov_exit = False
        self.fov_exit_time: float | None = None

    def leds_in_view(self) -> bool:
        """Whether every true LED projection is in both images now."""
        X_WB = self._h.plant.EvalBodyPoseInWorld(self._plant_context, self._body).GetAsMatrix4()
        uv, _ = self._rig.project(self._p_BL @ X_WB[:3, :3].T + X_WB[:3, 3])
        return bool(self._rig.in_image(uv).all())

    def check(self, t: float) -> bool:
        """Update the checks at time t; True when the run should stop."""
        h = self._h
        if not self.leds_in_view():
            if not self.fov_exit:
                self.fov_exit, self.fov_exit_time = True, t
            if h.scenario.features.respect_image_bounds:
                return True
        t0 = h.planner.get_plan_start_time(self._planner_context)
        if t0 is None:
            return False
        trajectory = h.planner.get_trajectory(self._planner_context)
        if trajectory is not None:
            if h.planner.get_trajectory_time(self._planner_context) < trajectory.t_end - 1e-9:
                return False  # the reference is not at the goal yet
        s = self._features_port.Eval(self._features_context)
        error = metrics.image_error_rms(s, h.goal_features) if np.all(np.isfinite(s)) else np.inf
        q = h.plant.GetPositions(self._plant_context, h.robot.arm).copy()
        self._window.append((t, error, q))
        while self._window and self._window[0][0] < t - self._hold - 1e-9:
            self._window.popleft()
        t_first, _, q_first = self._window[0]
        if t - t_first < self._hold - 1e-9:
            return False
        errors_ok = all(e < self._tolerance for _, e, _ in self._window)
        speed = np.max(np.abs(q - q_first)) / max(t - t_first, 1e-9)
        return bool(errors_ok and speed < self._speed)
