"""IbvsController: the sampled IBVS law of Park & Chung (2003), eqs. 10-12, as a Drake system.

A thin adapter over :func:`drake_ibvs.control.ibvs_joint_velocity`.

Ports (M feature points, N joints):

* input ``features`` (4M): current s (pixels), NaN for invisible points;
* input ``reference`` (4M): s*(t) from the planner (pixels); NaN = planner not ready;
* input ``reference_rate`` (4M): ds*/dt (pixels/s), read only when ``feedforward``;
* input ``jacobian`` (4M * N): the estimated J, row-major;
* output ``joint_velocity_command`` (N, rad/s), a zero-order hold of the discrete state;
* output ``reexploring`` (1): 1.0 while a re-exploration runs, else 0.0 (for the planner's
  ``hold`` and the estimator's ``reexploring`` inputs).

Every ``period`` s the held command is recomputed: while the exploration schedule is active
it is the schedule's command (the inputs are not read); afterwards it is eq. 12,
q_dot = J^+ (-gain (s - s*) + ds*/dt), scaled uniformly to the joint velocity limits; zero if the
reference contains NaN. With ``gain_at_goal`` the gain follows a
:class:`~drake_ibvs.control.ibvs_law.GainSchedule` of the RMS image error: ``gain`` far from
the goal, ``gain_at_goal`` at it.

Re-exploration (optional, a :class:`~drake_ibvs.control.exploration.Reexploration`): when,
after the start-up exploration, the RMS of s - s* over the coordinates seen exceeds its
``tracking_error_px``, the controller runs the exploration schedule again from the current
pose (the same moves, out and back) and raises ``reexploring`` for its duration; at most
``max_count`` times, ``min_interval_s`` of servo apart. The features lag the joints by a
period, so the planner and the estimator see the flag one period after the first move.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from drake_ibvs.control.exploration import ExplorationSchedule, Reexploration
from drake_ibvs.control.ibvs_law import (
    DEFAULT_DAMPING,
    DEFAULT_GAIN,
    PUMA560_MAX_JOINT_VELOCITY,
    GainSchedule,
    ibvs_joint_velocity_unchecked,
    joint_velocity_limits,
)
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem

__all__ = ["IbvsController"]

# Tolerance for "the exploration period is an integer multiple of the controller period" and
# for "the exploration speed is within the limits".
_RELATIVE_TOLERANCE = 1e-9


class IbvsController(NoWitnessLeafSystem):
    """Sampled IBVS controller with zero-order-hold joint velocity output.

    Args:
        num_points: M >= 1 feature points (per image).
        gain: lambda (1/s), 0 < lambda * period < 1 (default 2 1/s: lambda dt = 0.2 at 0.1 s);
            with ``gain_at_goal``, the gain far from the goal.
        gain_at_goal: None (constant gain) or lambda at zero image error (1/s), with the same
            bound.
        gain_error_scale_px: x0 of the schedule (pixels, > 0).
        period: controller / camera period (s).
        feedforward: add J^+ ds*/dt (reads ``reference_rate``).
        max_joint_velocity: None, a scalar or N limits (rad/s); default PUMA-560-like
            (1, 1, 1, 2, 2, 2) rad/s.
        exploration: start-up schedule (active on [0, duration)), or None.
        damping: mu >= 0 of the damped least-squares pseudo-inverse (pixels/rad).
        num_joints: N >= 1.
        reexploration: when to run ``exploration`` again (module docstring), or None.
    """

    def __init__(
        self,
        num_points: int,
        gain: float = DEFAULT_GAIN,
        period: float = 0.1,
        feedforward: bool = True,
        max_joint_velocity: float | Sequence[float] | np.ndarray | None = (
            PUMA560_MAX_JOINT_VELOCITY
        ),
        exploration: ExplorationSchedule | None = None,
        damping: float = DEFAULT_DAMPING,
        num_joints: int = 6,
        gain_at_goal: float | None = None,
        gain_error_scale_px: float = 10.0,
        reexploration: Reexploration | None = None,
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

        n = self._num_features
        self._features_port = self.DeclareVectorInputPort("features", n)
        self._reference_port = self.DeclareVectorInputPort("reference", n)
        self._reference_rate_port = self.DeclareVectorInputPort("reference_rate", n)
        self._jacobian_port = self.DeclareVectorInputPort("jacobian", n * self._num_joints)
        self._command_index = self.DeclareDiscreteState(self._num_joints)
        # [start time of the running re-exploration (NaN: none yet), how many so far]
        self._reexploration_index = self.DeclareDiscreteState(np.array([np.nan, 0.0]))
        self._reexploring_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self._command_port = self.DeclareStateOutputPort(
            "joint_velocity_command", self._command_index
        )
        self.DeclareStateOutputPort("reexploring", self._reexploring_index)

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
        """How many re-explorations have started in ``context``."""
        return int(context.get_discrete_state(self._reexploration_index).GetAtIndex(1))

    @property
    def max_joint_velocity(self) -> np.ndarray | None:
        """(N,) joint velocity limits (rad/s), or None."""
        return None if self._limits is None else self._limits.copy()

    def compute_command(self, context: Context) -> np.ndarray:
        """The command the next update will hold, from ``context``'s time and inputs.

        Returns:
            (N,) joint velocity (rad/s).
        """
        t = context.get_time()
        start = context.get_discrete_state(self._reexploration_index).GetAtIndex(0)
        return self._command(context, t, self._reexploring_since(t, start))

    def _command(self, context: Context, t: float, since: float | None) -> np.ndarray:
        """:meth:`compute_command`, given the time ``since`` the running re-exploration began
        (None: none is running)."""
        if self._exploration is not None and self._exploration.is_exploring(t):
            return self._exploration.command(t)
        if since is not None:
            return self._exploration.command(since)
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
        if self._reexploration is None:
            return None
        since = t - start  # NaN before the first one
        if since < self._exploration.duration - _RELATIVE_TOLERANCE * self._period:
            return since
        return None

    def _should_reexplore(self, context: Context, t: float, start: float, count: float) -> bool:
        """Whether the tracking error starts a re-exploration at t (module docstring), after
        ``count`` of them, the last one started at ``start``."""
        policy = self._reexploration
        if policy is None or self._exploration.is_exploring(t):
            return False
        if count >= policy.max_count:
            return False
        if count and t < start + self._exploration.duration + policy.min_interval_s - 1e-9:
            return False
        error = self._features_port.Eval(context) - self._reference_port.Eval(context)
        seen = error[np.isfinite(error)]
        return bool(seen.size) and math.sqrt(seen @ seen / seen.size) > policy.tracking_error_px

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        start, count = context.get_discrete_state(self._reexploration_index).get_value()
        if self._should_reexplore(context, t, start, count):
            discrete_state.set_value(self._reexploration_index, [t, count + 1.0])
            discrete_state.set_value(self._reexploring_index, [1.0])
            discrete_state.set_value(self._command_index, self._exploration.command(0.0))
            return
        since = self._reexploring_since(t, start)
        discrete_state.set_value(self._reexploring_index, [0.0 if since is None else 1.0])
        discrete_state.set_value(self._command_index, self._command(context, t, since))
