"""IbvsController: the sampled IBVS law of Park & Chung (2003), eqs. 10-12, as a Drake system.

A thin adapter over :func:`drake_ibvs.control.ibvs_joint_velocity`.

Ports (M feature points, N joints):

* input ``features`` (4M): current s (pixels), NaN for invisible points;
* input ``reference`` (4M): s*(t) from the planner (pixels); NaN = planner not ready;
* input ``reference_rate`` (4M): ds*/dt (pixels/s), read only when ``feedforward``;
* input ``jacobian`` (4M * N): the estimated J, row-major;
* output ``joint_velocity_command`` (N, rad/s), a zero-order hold of the discrete state;
* input ``fresh`` (1, optional): 0.0 when ``features`` is a held copy of an older frame
  (``FaultInjector``); unconnected: every frame is fresh;
* input ``reset`` (1, optional): 1.0 when the Jacobian estimate has been thrown away (the
  estimator's ``reset``); the controller then explores again; unconnected: never;
* input ``joint_positions`` (N, needed with ``joint_limits``): measured q (rad);
* output ``reexploring`` (1): while a re-exploration runs ``REEXPLORING_TO_REFIT`` (after a
  lost track) or ``REEXPLORING_TO_RESTART`` (after a stall or a reset), else 0.0 (for the
  estimator's ``reexploring`` input, and the planner's ``hold`` when ``hold_reference`` is not
  used);
* output ``hold_reference`` (1): 1.0 while s*(t) should stand still: a re-exploration runs or
  the controller waits with the arm stopped (for the planner's ``hold``);
* output ``waiting`` (1): why the arm is stopped: 0 not waiting, 1 too few points seen
  (``WAITING_FOR_POINTS``), 2 the frames are stale for too long (``WAITING_FOR_FRAMES``);
* output ``singular`` (1): 1.0 when the smallest singular value of the Jacobian rows used is
  below ``singular_threshold``;
* output ``joint_limit`` (1): 1.0 when a joint limit held the last command;
* output ``limited_joints`` (N): 1.0 for each joint a limit held in the last command.

Every ``period`` s the held command is recomputed: while the exploration schedule is active
it is the schedule's command (the inputs are not read); afterwards it is eq. 12,
q_dot = J^+ (-gain (s - s*) + ds*/dt), scaled uniformly to the joint velocity limits; zero if the
reference contains NaN. With ``gain_at_goal`` the gain follows a
:class:`~drake_ibvs.control.ibvs_law.GainSchedule` of the RMS image error: ``gain`` far from
the goal, ``gain_at_goal`` at it.

Re-exploration (optional, a :class:`~drake_ibvs.control.exploration.Reexploration`): when,
after the start-up exploration, the RMS of s - s* over the coordinates seen exceeds its
``tracking_error_px``, the controller runs the exploration schedule again from the current
pose (the same moves, out and back) and raises ``reexploring`` to ``REEXPLORING_TO_REFIT``
for its duration. With its ``stall_error_px`` a stall starts one too, flagged
``REEXPLORING_TO_RESTART``: s* has not changed for ``stall_time_s`` (fresh frames, enough
points seen, no exploration meanwhile), the RMS of s - s* over the coordinates seen has
averaged over ``stall_error_px`` in that time, and it has not fallen (the newer half of the
window averages over 0.9 of the older half). At most ``max_count`` in all, ``min_interval_s``
of servo apart. The features lag the joints by a period, so the planner and the estimator see
the flag one period after the first move. A ``reset`` also starts one, flagged
``REEXPLORING_TO_RESTART`` (it does not count against ``max_count``; during the start-up
exploration it is ignored: that exploration is already running). With
``image_sizes``, in a re-exploration after a stall each joint moves out the way that J
predicts keeps the LEDs further inside the images
(:func:`~drake_ibvs.control.exploration.inward_move_signs`); when even that would take an LED
out, the stall starts none. A stall ends near the goal, often near the border, where the
moves of a lost track, made from the middle of the path, seldom go; those keep the schedule's
directions (benchmarks/README.md, "faults.py": choosing them too lost fault-free runs).

Faults (all off by default, the command is then computed as before):

* fewer than ``min_points_per_camera`` points seen in either image: the command is zero and
  the controller waits (``waiting`` = 1) until enough are seen again; the planner holds s*(t)
  meanwhile if ``hold_reference`` drives its ``hold``. With the M = 5 LEDs, 3 per image keeps
  the 6 x 6 normal matrix of 12 rows well posed for an estimated J;
* a stale frame (``fresh`` = 0): the previous command is held for up to
  ``max_stale_periods`` consecutive periods (the arm goes on along the plan, the features
  would only show an old position); beyond, zero and ``waiting`` = 2;
* ``joint_limits`` (N, 2): the command is saturated so that q + period q_dot stays
  ``joint_limit_margin`` inside them, the other joints taking over
  (:func:`~drake_ibvs.control.ibvs_law.saturate_to_joint_rates`); ``joint_limit`` reports it.
  The exploratory moves are not limited;
* ``singular_threshold`` > 0: ``singular`` reports when the smallest singular value of the
  rows used falls below it. The damped law keeps the command bounded anyway.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from drake_ibvs.analysis.metrics import image_error_rms
from drake_ibvs.control.exploration import (
    REEXPLORING_TO_REFIT,
    REEXPLORING_TO_RESTART,
    ExplorationSchedule,
    Reexploration,
    inward_move_signs,
)
from drake_ibvs.control.ibvs_law import (
    DEFAULT_DAMPING,
    DEFAULT_GAIN,
    DEFAULT_GAIN_ERROR_SCALE_PX,
    DEFAULT_GAIN_FAR,
    GainSchedule,
    ibvs_joint_velocity_unchecked,
    ibvs_servo_command,
    joint_rate_bounds,
    joint_velocity_limits,
)
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem

__all__ = [
    "DEFAULT_JOINT_LIMIT_MARGIN",
    "DEFAULT_MIN_POINTS_PER_CAMERA",
    "DEFAULT_SINGULAR_THRESHOLD",
    "WAITING_FOR_FRAMES",
    "WAITING_FOR_POINTS",
    "IbvsController",
]

#: ``waiting`` codes.
WAITING_FOR_POINTS = 1
WAITING_FOR_FRAMES = 2
#: Wait with the arm stopped while fewer LEDs than this are seen in either image.
DEFAULT_MIN_POINTS_PER_CAMERA = 3
#: Distance kept from a joint limit (rad, about 3 deg).
DEFAULT_JOINT_LIMIT_MARGIN = 0.05
#: Report a near-singular Jacobian below this smallest singular value (px/rad): a few times
#: the damping, far under the weakest direction of a bent wrist (docs/design.md §6).
DEFAULT_SINGULAR_THRESHOLD = 5.0
# The status vector: [waiting, singular, joint_limit, consecutive stale frames, sigma_min],
# then one flag per joint, 1.0 where a limit held it (from index _JOINTS on).
_WAITING, _SINGULAR, _LIMITED, _STALE, _SIGMA, _JOINTS = range(6)
# A stall also means no progress: the newer half of the window's errors averages over this
# fraction of the older half's.
_STALL_PROGRESS = 0.9
# The kinds of re-exploration: after a lost track, after a stall.
_AFTER_LOSS, _AFTER_STALL = 0, 1

# Tolerance for "the exploration period is an integer multiple of the controller period" and
# for "the exploration speed is within the limits".
_RELATIVE_TOLERANCE = 1e-9


class IbvsController(NoWitnessLeafSystem):
    """Sampled IBVS controller with zero-order-hold joint velocity output.

    Args:
        num_points: M >= 1 feature points (per image).
        gain: lambda (1/s), 0 < lambda * period < 1; with ``gain_at_goal``, the gain far from
            the goal (default 3.75 falling to 2 1/s at the goal, the scenarios' servo).
        gain_at_goal: None (constant gain) or lambda at zero image error (1/s), with the same
            bound.
        gain_error_scale_px: x0 of the schedule (pixels, > 0).
        period: controller / camera period (s).
        feedforward: add J^+ ds*/dt (reads ``reference_rate``).
        max_joint_velocity: None (no limits, the default), a scalar or N limits (rad/s),
            e.g. ``PUMA560_MAX_JOINT_VELOCITY``.
        exploration: start-up schedule (active on [0, duration)), or None.
        damping: mu >= 0 of the damped least-squares pseudo-inverse (pixels/rad).
        num_joints: N >= 1.
        reexploration: when to run ``exploration`` again (module docstring), or None.
        min_points_per_camera: wait with the arm stopped while fewer points are seen in
            either image (0: never wait).
        max_stale_periods: stale frames over which the last command is held (>= 0).
        joint_limits: None or (N, 2) [lower, upper] joint limits (rad).
        joint_limit_margin: distance kept from them (rad, >= 0).
        singular_threshold: report ``singular`` below this smallest singular value (pixels /
            rad; default 5; 0: not computed).
        image_sizes: ((width, height), (width, height)) px of the left and right images, or
            None; with them a re-exploration after a stall moves every joint out the way that
            keeps the LEDs further inside the images, or does not start if they would leave
            (module docstring).
    """

    def __init__(
        self,
        num_points: int,
        gain: float = DEFAULT_GAIN_FAR,
        period: float = 0.1,
        feedforward: bool = True,
        max_joint_velocity: float | Sequence[float] | np.ndarray | None = None,
        exploration: ExplorationSchedule | None = None,
        damping: float = DEFAULT_DAMPING,
        num_joints: int = 6,
        gain_at_goal: float | None = DEFAULT_GAIN,
        gain_error_scale_px: float = DEFAULT_GAIN_ERROR_SCALE_PX,
        reexploration: Reexploration | None = None,
        min_points_per_camera: int = DEFAULT_MIN_POINTS_PER_CAMERA,
        max_stale_periods: int = 3,
        joint_limits: np.ndarray | Sequence[Sequence[float]] | None = None,
        joint_limit_margin: float = DEFAULT_JOINT_LIMIT_MARGIN,
        singular_threshold: float = DEFAULT_SINGULAR_THRESHOLD,
        image_sizes: Sequence[Sequence[float]] | None = None,
    ) -> None:
        super().__init__()
        if int(num_points) != num_points or num_points < 1:
            raise DrakeIbvsError(f"num_points must be a positive integer, got {num_points}.")
        if int(num_joints) != num_joints or num_joints < 1:
            raise DrakeIbvsError(f"num_joints must be a positive integer, got {num_joints}.")
        if not (np.isfinite(period) and period > 0.0):
            raise DrakeIbvsError(f"The controller period must be > 0 (s), got {period}.")
        for name, value in (("gain", gain), ("gain_at_goal", gain_at_goal)):
            if value is None:
                continue
            if not (np.isfinite(value) and value > 0.0):
                raise DrakeIbvsError(f"The servo {name} must be > 0 (1/s), got {value}.")
            if value * period >= 1.0:
                raise DrakeIbvsError(
                    f"{name} * period = {value * period:.3g} must be < 1 for the sampled loop "
                    f"(eq. 12) to converge without overshoot; use {name} < {1.0 / period:.3g} "
                    "1/s."
                )
        if not (np.isfinite(gain_error_scale_px) and gain_error_scale_px > 0.0):
            raise DrakeIbvsError(
                f"gain_error_scale_px must be > 0 (pixels), got {gain_error_scale_px}."
            )
        if not (np.isfinite(damping) and damping >= 0.0):
            raise DrakeIbvsError(f"The damping must be finite and >= 0, got {damping}.")
        self._num_points = int(num_points)
        self._num_joints = int(num_joints)
        self._num_features = 4 * self._num_points
        self._gain: float | GainSchedule = (
            float(gain)
            if gain_at_goal is None
            else GainSchedule(float(gain), float(gain_at_goal), float(gain_error_scale_px))
        )
        self._period = float(period)
        self._feedforward = bool(feedforward)
        self._limits = joint_velocity_limits(max_joint_velocity, self._num_joints)
        self._damping = float(damping)
        self._exploration = exploration
        if exploration is not None:
            self._check_exploration(exploration)
        if reexploration is not None and exploration is None:
            raise DrakeIbvsError("reexploration needs an exploration schedule to run again.")
        self._reexploration = reexploration
        if int(min_points_per_camera) != min_points_per_camera or not (
            0 <= min_points_per_camera <= self._num_points
        ):
            raise DrakeIbvsError(
                f"min_points_per_camera must be an integer in [0, {self._num_points}] (M), got "
                f"{min_points_per_camera}."
            )
        if int(max_stale_periods) != max_stale_periods or max_stale_periods < 0:
            raise DrakeIbvsError(
                f"max_stale_periods must be a non-negative integer, got {max_stale_periods}."
            )
        if not (np.isfinite(joint_limit_margin) and joint_limit_margin >= 0.0):
            raise DrakeIbvsError(
                f"joint_limit_margin must be >= 0 (rad), got {joint_limit_margin}."
            )
        if not (np.isfinite(singular_threshold) and singular_threshold >= 0.0):
            raise DrakeIbvsError(
                f"singular_threshold must be >= 0 (pixels/rad), got {singular_threshold}."
            )
        self._joint_limits = None
        if joint_limits is not None:
            limits = np.asarray(joint_limits, dtype=float)
            if limits.shape != (self._num_joints, 2) or not np.all(
                limits[:, 0] + 2.0 * joint_limit_margin < limits[:, 1]
            ):
                raise DrakeIbvsError(
                    f"joint_limits must be ({self._num_joints}, 2) [lower, upper] rad with "
                    f"lower + 2 margin < upper (margin {joint_limit_margin} rad), got "
                    f"{np.asarray(joint_limits).tolist()}."
                )
            self._joint_limits = limits
        self._min_points = int(min_points_per_camera)
        self._max_stale = int(max_stale_periods)
        self._joint_limit_margin = float(joint_limit_margin)
        self._singular_threshold = float(singular_threshold)
        self._image_upper = None
        if image_sizes is not None:
            sizes = np.asarray(image_sizes, dtype=float)
            if sizes.shape != (2, 2) or not np.all(np.isfinite(sizes) & (sizes > 0.0)):
                raise DrakeIbvsError(
                    "image_sizes must be ((width, height), (width, height)) px of the left and "
                    f"right images, got {np.asarray(image_sizes).tolist()}."
                )
            # (4M,): u then v of each point, the left image's M points, then the right's.
            self._image_upper = np.repeat(sizes, self._num_points, axis=0).ravel()
        self._guarded = bool(
            self._min_points or self._joint_limits is not None or self._singular_threshold
        )

        n = self._num_features
        self._features_port = self.DeclareVectorInputPort("features", n)
        self._reference_port = self.DeclareVectorInputPort("reference", n)
        self._reference_rate_port = self.DeclareVectorInputPort("reference_rate", n)
        self._jacobian_port = self.DeclareVectorInputPort("jacobian", n * self._num_joints)
        self._fresh_port = self.DeclareVectorInputPort("fresh", 1)
        self._reset_port = self.DeclareVectorInputPort("reset", 1)
        self._q_port = self.DeclareVectorInputPort("joint_positions", self._num_joints)
        self._command_index = self.DeclareDiscreteState(self._num_joints)
        # [start time of the running re-exploration (NaN: none yet), how many so far, how many
        # of those after a stall]
        self._reexploration_index = self.DeclareDiscreteState(np.array([np.nan, 0.0, 0.0]))
        self._reexploring_index = self.DeclareDiscreteState(1)
        # The direction (+1 or -1) of each joint's out move in the running re-exploration.
        self._signs_index = self.DeclareDiscreteState(np.ones(self._num_joints))
        # The stall window: [samples in it, s* at the last one (4M), the RMS errors of the last
        # K samples, newest first]; used with a stall test.
        self._stall_samples = 0
        if reexploration is not None and reexploration.stall_error_px is not None:
            self._stall_samples = max(1, round(reexploration.stall_time_s / self._period))
        self._stall_index = self.DeclareDiscreteState(
            np.concatenate([[0.0], np.full(n, np.nan), np.zeros(self._stall_samples)])
        )
        self._status_index = self.DeclareDiscreteState(self._cleared_status())
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self._command_port = self.DeclareStateOutputPort(
            "joint_velocity_command", self._command_index
        )
        self.DeclareStateOutputPort("reexploring", self._reexploring_index)
        for name, calc in (
            ("hold_reference", self._calc_hold_reference),
            ("waiting", lambda context, out: self._calc_status(context, out, _WAITING)),
            ("singular", lambda context, out: self._calc_status(context, out, _SINGULAR)),
            ("joint_limit", lambda context, out: self._calc_status(context, out, _LIMITED)),
        ):
            self.DeclareVectorOutputPort(name, 1, calc, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "limited_joints",
            self._num_joints,
            self._calc_limited_joints,
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _cleared_status(self, stale: float = 0.0) -> np.ndarray:
        """A status vector with no flag raised, ``stale`` consecutive stale frames."""
        status = np.zeros(_JOINTS + self._num_joints)
        status[_STALE], status[_SIGMA] = stale, np.nan
        return status

    def _check_exploration(self, exploration: ExplorationSchedule) -> None:
        if exploration.num_joints != self._num_joints:
            raise DrakeIbvsError(
                f"The exploration schedule has {exploration.num_joints} joints, the controller "
                f"{self._num_joints}."
            )
        ratio = exploration.period / self._period
        if round(ratio) < 1 or abs(ratio - round(ratio)) > _RELATIVE_TOLERANCE * ratio:
            raise DrakeIbvsError(
                f"The exploration period ({exploration.period} s) must be an integer multiple "
                f"of the controller period ({self._period} s)."
            )
        if self._limits is not None and np.any(
            exploration.speed > self._limits * (1.0 + _RELATIVE_TOLERANCE)
        ):
            raise DrakeIbvsError(
                f"The exploration speed amplitude / period = {exploration.speed:.3g} rad/s "
                f"exceeds the joint velocity limits {self._limits.tolist()} rad/s; reduce the "
                "amplitude or lengthen the exploration period."
            )

    @property
    def gain(self) -> float | GainSchedule:
        """lambda (1/s), or the :class:`GainSchedule` of the image error."""
        return self._gain

    @property
    def period(self) -> float:
        """Controller period (s)."""
        return self._period

    @property
    def exploration(self) -> ExplorationSchedule | None:
        """The start-up schedule, or None."""
        return self._exploration

    @property
    def reexploration(self) -> Reexploration | None:
        """When the exploration runs again, or None."""
        return self._reexploration

    def reexploration_count(self, context: Context) -> int:
        """How many re-explorations have started in ``context`` (after lost tracks and after
        stalls; not those of a ``reset``)."""
        return int(context.get_discrete_state(self._reexploration_index).GetAtIndex(1))

    def stall_reexploration_count(self, context: Context) -> int:
        """How many of :meth:`reexploration_count` a stall started."""
        return int(context.get_discrete_state(self._reexploration_index).GetAtIndex(2))

    def waiting(self, context: Context) -> int:
        """Why the arm is stopped in ``context``: 0 (not), ``WAITING_FOR_POINTS`` or
        ``WAITING_FOR_FRAMES``."""
        return int(context.get_discrete_state(self._status_index).GetAtIndex(_WAITING))

    def min_singular_value(self, context: Context) -> float:
        """The smallest singular value of the Jacobian rows of the last command (pixels/rad;
        NaN unless ``singular_threshold`` > 0)."""
        return float(context.get_discrete_state(self._status_index).GetAtIndex(_SIGMA))

    def _calc_status(self, context: Context, output, index: int) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._status_index).GetAtIndex(index))

    def _calc_limited_joints(self, context: Context, output) -> None:
        output.SetFromVector(context.get_discrete_state(self._status_index).value()[_JOINTS:])

    def _calc_hold_reference(self, context: Context, output) -> None:
        reexploring = context.get_discrete_state(self._reexploring_index).GetAtIndex(0)
        waiting = context.get_discrete_state(self._status_index).GetAtIndex(_WAITING)
        output.SetAtIndex(0, 1.0 if reexploring > 0.5 or waiting > 0.5 else 0.0)

    @property
    def joint_limits(self) -> np.ndarray | None:
        """(N, 2) joint limits (rad), or None."""
        return None if self._joint_limits is None else self._joint_limits.copy()

    @property
    def max_joint_velocity(self) -> np.ndarray | None:
        """(N,) joint velocity limits (rad/s), or None."""
        return None if self._limits is None else self._limits.copy()

    def _command(self, context: Context, t: float, since: float | None) -> np.ndarray:
        """The command the update holds at time t, given the time ``since`` the running
        re-exploration began (None: none is running)."""
        if self._exploration is not None and self._exploration.is_exploring(t):
            return self._exploration.command(t)
        if since is not None:
            signs = context.get_discrete_state(self._signs_index).get_value()
            return self._exploration.command(since) * signs
        s_star = self._reference_port.Eval(context)
        if not math.isfinite(s_star.sum()):  # the planner has not planned yet
            return np.zeros(self._num_joints)
        s = self._features_port.Eval(context)
        J = self._jacobian_port.Eval(context).reshape(self._num_features, self._num_joints)
        rate = self._reference_rate_port.Eval(context) if self._feedforward else None
        return ibvs_joint_velocity_unchecked(
            J, s, s_star, self._gain, rate, self._limits, self._damping
        )

    def _reexploring_since(self, t: float, start: float) -> float | None:
        """Time since the start of the running re-exploration (s), or None; ``start`` is when
        the last one began (NaN: none yet)."""
        if self._exploration is None:
            return None
        since = t - start  # NaN before the first one
        if since < self._exploration.duration - _RELATIVE_TOLERANCE * self._period:
            return since
        return None

    def _reexploration_due(
        self, context: Context, t: float, start: float, count: float, stalled: bool
    ) -> int | None:
        """Which re-exploration starts at t (module docstring), after ``count`` of them, the
        last one started at ``start``: ``_AFTER_STALL`` (``stalled``), ``_AFTER_LOSS`` (the
        tracking error) or None."""
        policy = self._reexploration
        if policy is None or self._exploration.is_exploring(t) or count >= policy.max_count:
            return None
        if count and t < start + self._exploration.duration + policy.min_interval_s - 1e-9:
            return None
        s = self._features_port.Eval(context)
        if self._too_few_points(s):  # waiting for the points, not lost on the track
            return None
        if stalled:
            return _AFTER_STALL
        if policy.tracking_error_px is None:
            return None
        lost = image_error_rms(s, self._reference_port.Eval(context)) > policy.tracking_error_px
        return _AFTER_LOSS if lost else None

    def _stall_test(self, context: Context, t: float, stale: bool) -> tuple[np.ndarray, bool]:
        """The stall window (state layout above) after the sample at t, and whether it shows a
        stall (module docstring). The window restarts unless s* stands where it stood, on a
        fresh frame with enough points and no exploration."""
        window = context.get_discrete_state(self._stall_index).get_value().copy()
        n = self._num_features
        s_star = self._reference_port.Eval(context)
        s = self._features_port.Eval(context)
        at_rest = bool(np.array_equal(s_star, window[1 : 1 + n])) and math.isfinite(s_star.sum())
        start = context.get_discrete_state(self._reexploration_index).GetAtIndex(0)
        exploring = self._exploration.is_exploring(t) or (
            self._reexploring_since(t, start) is not None
        )
        window[1 : 1 + n] = s_star
        error = image_error_rms(s, s_star)  # NaN when no point is seen
        if not at_rest or stale or exploring or math.isnan(error) or self._too_few_points(s):
            window[0] = 0.0
            return window, False
        errors = window[1 + n :]  # newest first
        errors[1:] = errors[:-1].copy()
        errors[0] = error
        window[0] = min(window[0] + 1.0, errors.size)
        half = errors.size // 2
        stalled = (
            window[0] >= errors.size
            and errors.mean() > self._reexploration.stall_error_px
            and errors[:half].mean() > _STALL_PROGRESS * errors[half:].mean()
        )
        if stalled:
            window[0] = 0.0  # a new window after this one
        return window, bool(stalled)

    def _inward_signs(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The out-move directions of a re-exploration starting now, and the room they keep
        (:func:`~drake_ibvs.control.exploration.inward_move_signs`)."""
        J = self._jacobian_port.Eval(context).reshape(self._num_features, self._num_joints)
        s = self._features_port.Eval(context)
        return inward_move_signs(s, J, self._exploration.amplitude_rad, self._image_upper)

    def _too_few_points(self, s: np.ndarray) -> bool:
        """Fewer than ``min_points_per_camera`` points of ``s`` (4M,) seen in an image."""
        if not self._min_points:
            return False
        seen = np.isfinite(s[0::2])  # (2M,) left points then right
        m = self._num_points
        return min(int(seen[:m].sum()), int(seen[m:].sum())) < self._min_points

    def _reset_requested(self, context: Context, t: float) -> bool:
        """Whether a ``reset`` starts a re-exploration at t (module docstring)."""
        return (
            self._exploration is not None
            and not self._exploration.is_exploring(t)
            and self._reset_port.HasValue(context)
            and self._reset_port.Eval(context)[0] > 0.5
        )

    def _joint_rate_bounds(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint velocities (N,) that keep q a margin inside the limits."""
        if not self._q_port.HasValue(context):
            raise DrakeIbvsError(
                "IbvsController: joint_limits need the joint_positions input (the measured q); "
                "connect it."
            )
        q = np.asarray(self._q_port.Eval(context), dtype=float)
        return joint_rate_bounds(q, self._joint_limits, self._joint_limit_margin, self._period)

    def _guarded_command(
        self, context: Context, t: float, since: float | None, stale: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """The command and the new status vector when a fault guard is on (module
        docstring)."""
        previous = context.get_discrete_state(self._status_index).get_value()
        status = self._cleared_status(previous[_STALE])
        n = self._num_joints
        exploring = self._exploration is not None and (
            self._exploration.is_exploring(t) or since is not None
        )
        if exploring:
            status[_STALE] = 0.0
            return self._command(context, t, since), status
        s_star = self._reference_port.Eval(context)
        if not math.isfinite(s_star.sum()):  # the planner has not planned yet
            status[_STALE] = 0.0
            return np.zeros(n), status
        if stale:
            status[_STALE] += 1.0
            was_servoing = not (
                context.get_discrete_state(self._reexploring_index).GetAtIndex(0) > 0.5
                or (
                    self._exploration is not None
                    and self._exploration.is_exploring(t - self._period)
                )
            )
            if status[_STALE] <= self._max_stale and was_servoing:
                status[_SINGULAR], status[_LIMITED] = previous[_SINGULAR], previous[_LIMITED]
                status[_SIGMA], status[_JOINTS:] = previous[_SIGMA], previous[_JOINTS:]
                command = context.get_discrete_state(self._command_index).get_value().copy()
                if self._joint_limits is not None:  # the joints moved on: clip it again
                    command = np.clip(command, *self._joint_rate_bounds(context))
                return command, status
            status[_WAITING] = WAITING_FOR_FRAMES
            return np.zeros(n), status
        status[_STALE] = 0.0
        s = self._features_port.Eval(context)
        if self._too_few_points(s):
            status[_WAITING] = WAITING_FOR_POINTS
            return np.zeros(n), status
        J = self._jacobian_port.Eval(context).reshape(self._num_features, n)
        rate = self._reference_rate_port.Eval(context) if self._feedforward else None
        bounds = None if self._joint_limits is None else self._joint_rate_bounds(context)
        command = ibvs_servo_command(
            J,
            s,
            s_star,
            self._gain,
            rate,
            self._limits,
            self._damping,
            bounds,
            singular_values=self._singular_threshold > 0.0,
        )
        status[_LIMITED] = 1.0 if command.limited.any() else 0.0
        status[_JOINTS:] = command.limited
        status[_SIGMA] = command.min_singular_value
        status[_SINGULAR] = 1.0 if command.min_singular_value < self._singular_threshold else 0.0
        return command.q_dot, status

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        start, count, stalls = context.get_discrete_state(self._reexploration_index).get_value()
        stale = self._fresh_port.HasValue(context) and self._fresh_port.Eval(context)[0] < 0.5
        reset = self._reset_requested(context, t)
        stalled = False
        if self._stall_samples:
            window, stalled = self._stall_test(context, t, stale)
            discrete_state.set_value(self._stall_index, window)
        kind = None
        if not (reset or stale):
            kind = self._reexploration_due(context, t, start, count, stalled)
        signs = np.ones(self._num_joints)
        if kind == _AFTER_STALL and self._image_upper is not None:
            signs, room = self._inward_signs(context)
            if room.min() < 0.0:
                kind = None  # the moves would take an LED out of view: better stay short
        if reset or kind is not None:
            counted = 0.0 if reset else 1.0
            stalls += 1.0 if kind == _AFTER_STALL else 0.0
            discrete_state.set_value(self._reexploration_index, [t, count + counted, stalls])
            restart = reset or kind == _AFTER_STALL
            flag = REEXPLORING_TO_RESTART if restart else REEXPLORING_TO_REFIT
            discrete_state.set_value(self._reexploring_index, [flag])
            discrete_state.set_value(self._signs_index, signs)
            discrete_state.set_value(self._command_index, self._exploration.command(0.0) * signs)
            if self._guarded or self._fresh_port.HasValue(context):
                discrete_state.set_value(self._status_index, self._cleared_status())
            return
        since = self._reexploring_since(t, start)
        if since is None:
            discrete_state.set_value(self._reexploring_index, [0.0])
        if not (self._guarded or self._fresh_port.HasValue(context)):
            discrete_state.set_value(self._command_index, self._command(context, t, since))
            return
        command, status = self._guarded_command(context, t, since, stale)
        discrete_state.set_value(self._command_index, command)
        discrete_state.set_value(self._status_index, status)
