"""The visual servo's settings in a scenario: planner, Jacobian estimator, IBVS controller and
the exploratory moves. Each dataclass checks itself (``validate``).

(No ``from __future__ import annotations``: ``yaml_load_typed`` reads the field types.)
"""

from dataclasses import dataclass

import numpy as np

from drake_ibvs.control.exploration import DEFAULT_EXPLORATION_AMPLITUDE
from drake_ibvs.control.ibvs_law import (
    DEFAULT_DAMPING,
    DEFAULT_GAIN,
    DEFAULT_GAIN_ERROR_SCALE_PX,
    DEFAULT_GAIN_FAR,
)
from drake_ibvs.control.jacobian_update import (
    DEFAULT_FORGETTING,
    DEFAULT_INITIAL_COVARIANCE,
    DEFAULT_MIN_JOINT_STEP,
)
from drake_ibvs.control.modes import EXPLORATION_VIEW_USES, REFERENCES
from drake_ibvs.control.pacing import PACE_WHEN, TrackingPace
from drake_ibvs.control.timing import DEFAULT_MIN_DURATION, DEFAULT_PEAK_FEATURE_SPEED
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry import ESTIMATORS
from drake_ibvs.systems.broyden_jacobian_estimator import DEFAULT_INNOVATION_FLOOR_PX
from drake_ibvs.systems.ibvs_controller import (
    DEFAULT_JOINT_LIMIT_MARGIN,
    DEFAULT_MIN_POINTS_PER_CAMERA,
    DEFAULT_SINGULAR_THRESHOLD,
)
from drake_ibvs.systems.image_trajectory_planner import DEFAULT_MAX_EXTRA_POSES

__all__ = ["ControllerConfig", "EstimatorConfig", "ExplorationConfig", "PlannerConfig"]


def _positive(where: str, key: str, value: float, unit: str = "") -> None:
    if not (np.isfinite(value) and value > 0):
        raise DrakeIbvsError(f"{where}: {key} must be > 0{unit}, got {value}.")


def _non_negative(where: str, key: str, value: float, unit: str = "") -> None:
    if not (np.isfinite(value) and value >= 0):
        raise DrakeIbvsError(f"{where}: {key} must be >= 0{unit}, got {value}.")


@dataclass
class ControllerConfig:
    """``IbvsController`` settings (eq. 12).

    The defaults are the paper scenarios' servo: the ideal joint-velocity loop of eq. 12 with
    no limits, at the gain that reproduces Figs. 7a and 8a (the paper gives neither), lowered
    near the goal, where the pixel noise sets the final joint error.

    Attributes:
        gain: lambda (1/s), lambda * camera_period < 1; with ``gain_at_goal``, the gain far
            from the goal.
        gain_at_goal: lambda at zero image error (1/s), same bound; null for a constant gain
            (``drake_ibvs.control.ibvs_law.GainSchedule``).
        gain_error_scale_px: the RMS image error (px) over which the gain rises from
            ``gain_at_goal`` to ``gain`` (63 % of the way at this error).
        feedforward: add J^+ ds*/dt.
        max_joint_velocity: per-joint limits (rad/s, uniform scaling), one value for all
            joints, or null for none (PUMA-like: [1, 1, 1, 2, 2, 2]).
        damping: mu (px/rad) of the damped least-squares pseudo-inverse.
        min_points_per_camera: stop the arm and wait while fewer LEDs are seen in either image
            (0: never wait).
        max_stale_periods: over at most this many stale frames (no new image) the last
            command is held; then the arm stops and waits.
        respect_joint_limits: keep q inside the arm's joint limits (less
            ``joint_limit_margin``, rad) by saturating the command.
        singular_threshold: report a singular Jacobian below this smallest singular value
            (px/rad; 0: not checked). The default, 5 px/rad, is a wrist within about 6 deg of
            q5 = 0 on the PUMA's exact J; bent wrists have 26-40 px/rad.
    """

    gain: float = DEFAULT_GAIN_FAR
    gain_at_goal: float | None = DEFAULT_GAIN
    gain_error_scale_px: float = DEFAULT_GAIN_ERROR_SCALE_PX
    feedforward: bool = True
    max_joint_velocity: list[float] | None = None
    damping: float = DEFAULT_DAMPING
    min_points_per_camera: int = DEFAULT_MIN_POINTS_PER_CAMERA
    max_stale_periods: int = 3
    respect_joint_limits: bool = False
    joint_limit_margin: float = DEFAULT_JOINT_LIMIT_MARGIN
    singular_threshold: float = DEFAULT_SINGULAR_THRESHOLD

    def validate(self, where: str, camera_period: float) -> None:
        gains = [("gain", self.gain)]
        if self.gain_at_goal is not None:
            gains.append(("gain_at_goal", self.gain_at_goal))
        for key, value in gains:
            unit = " (1/s), or null for a constant gain" if key == "gain_at_goal" else " (1/s)"
            _positive(where, f"controller.{key}", value, unit)
            if value * camera_period >= 1.0:
                raise DrakeIbvsError(
                    f"{where}: controller.{key} * camera_period must be < 1 (eq. 12), got "
                    f"{value} * {camera_period}; use a gain below {1.0 / camera_period:g} 1/s."
                )
        _positive(where, "controller.gain_error_scale_px", self.gain_error_scale_px, " (px)")
        _non_negative(where, "controller.damping", self.damping, " (px/rad)")
        _non_negative(where, "controller.joint_limit_margin", self.joint_limit_margin, " (rad)")
        _non_negative(where, "controller.singular_threshold", self.singular_threshold, " (px/rad)")
        for key in ("min_points_per_camera", "max_stale_periods"):
            if getattr(self, key) < 0:
                raise DrakeIbvsError(f"{where}: controller.{key} must be >= 0.")
        if self.max_joint_velocity is not None:
            limits = np.asarray(self.max_joint_velocity, dtype=float)
            if limits.size not in (1, 6) or not np.all(np.isfinite(limits) & (limits > 0)):
                raise DrakeIbvsError(
                    f"{where}: controller.max_joint_velocity must be 6 positive limits (rad/s), "
                    f"one for all joints, or null for none, got {self.max_joint_velocity}."
                )


@dataclass
class ExplorationConfig:
    """The out-and-back single-joint motions that give the initial Jacobian and the views.

    Attributes:
        amplitude_rad: a, the displacement of each move (rad); each move lasts one camera
            period, so the command is a / camera_period.
        reexplore_tracking_error_px: with the planned reference and an estimated J, run the
            moves again when the RMS of s - s*(t) exceeds this (px); null = never
            (``drake_ibvs.control.exploration.Reexploration``).
        max_reexplorations: at most this many per run, whichever test starts them.
        reexplore_interval_s: the servo runs at least this long between two (s).
        reexplore_stall_error_px: with the Broyden estimator, also run them, and learn J
            again as the run began, when s*(t) has stood still for ``reexplore_stall_time_s``,
            the RMS of s - s* has averaged over this (px) in that time and has not fallen:
            the arm has stopped short of the goal; null = never. (RLS learnt again from zero
            is a least-squares fit of the moves, which left the arm as short as before.)
        reexplore_stall_time_s: the window of that test (s).
    """

    amplitude_rad: float = DEFAULT_EXPLORATION_AMPLITUDE
    reexplore_tracking_error_px: float | None = 25.0
    max_reexplorations: int = 2
    reexplore_interval_s: float = 2.0
    reexplore_stall_error_px: float | None = None
    reexplore_stall_time_s: float = 3.0

    def validate(self, where: str) -> None:
        _positive(where, "exploration.amplitude_rad", self.amplitude_rad, " (rad)")
        if self.reexplore_tracking_error_px is not None:
            _positive(
                where,
                "exploration.reexplore_tracking_error_px",
                self.reexplore_tracking_error_px,
                " (px; null = never)",
            )
        if self.max_reexplorations < 1:
            raise DrakeIbvsError(
                f"{where}: exploration.max_reexplorations must be >= 1, got "
                f"{self.max_reexplorations}."
            )
        _non_negative(where, "exploration.reexplore_interval_s", self.reexplore_interval_s, " s")
        if self.reexplore_stall_error_px is not None:
            _positive(
                where,
                "exploration.reexplore_stall_error_px",
                self.reexplore_stall_error_px,
                " (px; null = never)",
            )
        _positive(where, "exploration.reexplore_stall_time_s", self.reexplore_stall_time_s, " s")


@dataclass
class EstimatorConfig:
    """``BroydenJacobianEstimator`` settings (the scenario's ``jacobian`` picks the method;
    ignored with a true Jacobian).

    Attributes:
        forgetting: rho in (0, 1] (rls).
        initial_covariance: P_0 = p I (rls, and the initial fit).
        min_joint_step: no update while |dq| < this (rad).
        broyden_step: alpha in (0, 1] (broyden).
        initial_fit: fit the first J to the exploratory moves by least squares (both methods);
            false: the method's own update from J = 0 (the paper's).
        innovation_gate: k of the outlier gate: skip the rows of a point whose innovation
            |ds - J dq| exceeds k times the median over the points (0: no gate).
        innovation_floor_px: innovations up to this always pass the gate (px).
        min_image_step_px: after the exploratory moves, skip secants whose RMS image change
            is under this (px; 0 = off): near the goal they are mostly pixel noise.
    """

    forgetting: float = DEFAULT_FORGETTING
    initial_covariance: float = DEFAULT_INITIAL_COVARIANCE
    min_joint_step: float = DEFAULT_MIN_JOINT_STEP
    broyden_step: float = 1.0
    initial_fit: bool = False
    innovation_gate: float = 0.0
    innovation_floor_px: float = DEFAULT_INNOVATION_FLOOR_PX
    min_image_step_px: float = 0.0

    def validate(self, where: str) -> None:
        if not 0.0 < self.forgetting <= 1.0:
            raise DrakeIbvsError(
                f"{where}: estimator.forgetting must be in (0, 1], got {self.forgetting}."
            )
        if not 0.0 < self.broyden_step <= 1.0:
            raise DrakeIbvsError(
                f"{where}: estimator.broyden_step must be in (0, 1], got {self.broyden_step}."
            )
        _positive(where, "estimator.initial_covariance", self.initial_covariance)
        _non_negative(where, "estimator.min_joint_step", self.min_joint_step, " (rad)")
        _non_negative(where, "estimator.innovation_gate", self.innovation_gate, " (0 = off)")
        _non_negative(where, "estimator.innovation_floor_px", self.innovation_floor_px, " (px)")
        _non_negative(where, "estimator.min_image_step_px", self.min_image_step_px, " (px)")


@dataclass
class PlannerConfig:
    """``ImageTrajectoryPlanner`` settings. The planner plans once, one camera period after
    the exploration ends (its image then shows the arm back at the start).

    Attributes:
        reference: "planned" (the paper's method) or "direct" (s* = goal image, plain IBVS).
        views: n, the number of intermediate views.
        method: the projective-motion estimator ("bundle", "full", ...); null = the default.
        knot_index: the LED that moves on the straight line.
        exploration_views_as: "extra_poses" (for F and the plane at infinity) or
            "calibration" (for F only).
        max_extra_poses: with "extra_poses", how many of the most distinct views also fix the
            plane at infinity (the others serve F only); null = all of them.
        peak_feature_speed: v_peak (px/s) of the trajectory-duration rule.
        min_duration: minimum trajectory duration (s).
        duration: a fixed trajectory duration (s); null = from the rule.
        pace_tracking_error_px: [start, stop] (px): s*(t) slows while the RMS tracking error
            of the points seen is over start, to ``pace_min_rate`` at stop
            (:class:`~drake_ibvs.control.pacing.TrackingPace`); null = as timed.
        pace_min_rate: the slowest rate of a paced reference, in [0, 1).
        pace_when: "faults" (pace only while a point is missing or a frame stale) or "always".
    """

    reference: str = "planned"
    views: int = 6
    method: str | None = None
    knot_index: int = 0
    exploration_views_as: str = "extra_poses"
    max_extra_poses: int | None = DEFAULT_MAX_EXTRA_POSES
    peak_feature_speed: float = DEFAULT_PEAK_FEATURE_SPEED
    min_duration: float = DEFAULT_MIN_DURATION
    duration: float | None = None
    pace_tracking_error_px: list[float] | None = None
    pace_min_rate: float = 0.25
    pace_when: str = "faults"

    def tracking_pace(self) -> TrackingPace | None:
        """The :class:`TrackingPace` these settings give, or None."""
        if self.pace_tracking_error_px is None:
            return None
        start, stop = self.pace_tracking_error_px
        return TrackingPace(start, stop, self.pace_min_rate, self.pace_when)

    def validate(self, where: str) -> None:
        choices = (
            ("planner.reference", self.reference, REFERENCES),
            ("planner.pace_when", self.pace_when, PACE_WHEN),
            ("planner.exploration_views_as", self.exploration_views_as, EXPLORATION_VIEW_USES),
        )
        if self.method is not None:
            choices += (("planner.method (null = the default)", self.method, tuple(ESTIMATORS)),)
        for key, value, allowed in choices:
            if value not in allowed:
                raise DrakeIbvsError(f"{where}: {key} must be one of {allowed}, got {value!r}.")
        if self.views < 1:
            raise DrakeIbvsError(f"{where}: planner.views must be >= 1, got {self.views}.")
        if self.max_extra_poses is not None and self.max_extra_poses < 1:
            raise DrakeIbvsError(
                f"{where}: planner.max_extra_poses must be >= 1 (null = all), got "
                f"{self.max_extra_poses}."
            )
        _positive(where, "planner.peak_feature_speed", self.peak_feature_speed, " (px/s)")
        _positive(where, "planner.min_duration", self.min_duration, " s")
        if self.duration is not None:
            _positive(where, "planner.duration", self.duration, " s (null = from the rule)")
        pace = self.pace_tracking_error_px
        if pace is not None and len(pace) != 2:
            raise DrakeIbvsError(
                f"{where}: planner.pace_tracking_error_px must be [start, stop] (px) or null, "
                f"got {pace}."
            )
        try:
            self.tracking_pace()
        except DrakeIbvsError as error:
            raise DrakeIbvsError(f"{where}: planner.pace_*: {error}") from None
