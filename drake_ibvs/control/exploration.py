"""Exploratory joint motions that give the initial image Jacobian (pure numpy).

Park & Chung estimate J on line, never from the model (docs/design.md §2); the estimator starts from
J = 0 and the first columns come from small single-joint moves at the start. For joint i
(0-based) the schedule commands, in two consecutive periods of length T,

    [2iT, (2i+1)T):      q_dot = +(a / T) e_i      (joint i moves out by a)
    [(2i+1)T, (2i+2)T):  q_dot = -(a / T) e_i      (and back)

so the arm is back at its start after N joints (duration 2 N T). Sampled every T, each period's
joint increment is +-a e_i: mutually orthogonal steps, from which RLS (J = 0, P = p I, p large),
full-step Broyden (J = 0, alpha = 1) or the estimator's least-squares initial fit recover the N
finite-difference columns. A partial Broyden step alpha leaves each column at
1 - (1 - alpha)^2 of its finite difference (0.51 at alpha = 0.3).

Default amplitude a = 0.1 rad (5.7 deg): at the paper's 100 ms period it is a 1 rad/s command,
within the arm joints' velocity limit; it moves the features by tens of pixels, ten times the
paper's +-3 px noise, while the first-order (finite-difference) error, ~a/2 of J's variation per
radian, stays ~5 %, and the gripper stays in view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["DEFAULT_EXPLORATION_AMPLITUDE", "ExplorationSchedule", "Reexploration"]

#: a (rad), see the module docstring.
DEFAULT_EXPLORATION_AMPLITUDE = 0.1

# Relative tolerance on t / T when deciding which period a sample time falls in: periodic event
# times k T are computed in floating point and may land a few ulps on either side.
_TIME_TOLERANCE = 1e-6


class ExplorationSchedule:
    """Fixed out-and-back single-joint velocity commands at the start of a task.

    Args:
        amplitude_rad: a > 0, the joint displacement of each move (rad).
        period: T > 0, length of one move (s); normally the camera period.
        num_joints: N >= 1.
    """

    def __init__(
        self,
        amplitude_rad: float = DEFAULT_EXPLORATION_AMPLITUDE,
        period: float = 0.1,
        num_joints: int = 6,
    ) -> None:
        if not (np.isfinite(amplitude_rad) and amplitude_rad > 0.0):
            raise DrakeIbvsError(
                f"The exploration amplitude must be a positive angle (rad), got {amplitude_rad}."
            )
        if not (np.isfinite(period) and period > 0.0):
            raise DrakeIbvsError(f"The exploration period must be > 0 (s), got {period}.")
        if int(num_joints) != num_joints or num_joints < 1:
            raise DrakeIbvsError(f"num_joints must be a positive integer, got {num_joints}.")
        self._amplitude = float(amplitude_rad)
        self._period = float(period)
        self._num_joints = int(num_joints)

    @property
    def amplitude_rad(self) -> float:
        """a, the displacement of each single-joint move (rad)."""
        return self._amplitude

    @property
    def period(self) -> float:
        """T, the duration of one move (s)."""
        return self._period

    @property
    def num_joints(self) -> int:
        """N, the number of joints."""
        return self._num_joints

    @property
    def speed(self) -> float:
        """a / T, the magnitude of every non-zero command (rad/s)."""
        return self._amplitude / self._period

    @property
    def num_moves(self) -> int:
        """2 N, the number of single-joint moves (one joint increment per period each)."""
        return 2 * self._num_joints

    @property
    def duration(self) -> float:
        """2 N T (s): the schedule is active on [0, duration)."""
        return 2 * self._num_joints * self._period

    def _step(self, t: float) -> int:
        """Index k of the period [kT, (k+1)T) containing t (tolerant to round-off)."""
        return int(np.floor(t / self._period + _TIME_TOLERANCE))

    def is_exploring(self, t: float) -> bool:
        """True for t in [0, duration) (s)."""
        return 0 <= self._step(t) < 2 * self._num_joints

    def command(self, t: float) -> np.ndarray:
        """Joint velocity command at time t (s).

        Returns:
            (N,) q_dot (rad/s): +-(a/T) on one joint while exploring, zeros otherwise.
        """
        q_dot = np.zeros(self._num_joints)
        k = self._step(t)
        if 0 <= k < 2 * self._num_joints:
            q_dot[k // 2] = self.speed if k % 2 == 0 else -self.speed
        return q_dot

    def pose_sample_times(self) -> np.ndarray:
        """Sample times (2i+1) T, i = 0..N-1, at which joint i is at its "out" pose q0 + a e_i.

        Returns:
            (N,) times (s); useful for recording extra stereo views of the gripper.
        """
        return (2 * np.arange(self._num_joints) + 1) * self._period

    def __repr__(self) -> str:
        return (
            f"ExplorationSchedule(amplitude_rad={self._amplitude}, period={self._period}, "
            f"num_joints={self._num_joints})"
        )


@dataclass(frozen=True)
class Reexploration:
    """When to run the exploration again during the servo: the estimated J has gone wrong.

    With an estimated Jacobian the features can drift away from the planned s*(t): the servo
    then commands motions whose image motion J_true q_dot differs from the intended one, and
    the secant updates along that path do not repair the other directions. When the RMS of
    s - s*(t) exceeds ``tracking_error_px`` the controller runs the exploration schedule again
    from where the arm stands, the planner holds s*(t) meanwhile, and the estimator fits J to
    the new moves (benchmarks/README.md, "tasks.py": with the exact J the same plans are
    tracked within 6-7 px).

    Attributes:
        tracking_error_px: RMS of s - s*(t) (pixels) that starts a re-exploration (> 0).
        max_count: at most this many per task (>= 1).
        min_interval_s: the servo runs at least this long between two (s, >= 0).
    """

    tracking_error_px: float = 25.0
    max_count: int = 2
    min_interval_s: float = 2.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.tracking_error_px) and self.tracking_error_px > 0.0):
            raise DrakeIbvsError(
                f"Reexploration.tracking_error_px must be > 0 (pixels), got "
                f"{self.tracking_error_px}."
            )
        if int(self.max_count) != self.max_count or self.max_count < 1:
            raise DrakeIbvsError(
                f"Reexploration.max_count must be a positive integer, got {self.max_count}."
            )
        if not (np.isfinite(self.min_interval_s) and self.min_interval_s >= 0.0):
            raise DrakeIbvsError(
                f"Reexploration.min_interval_s must be >= 0 (s), got {self.min_interval_s}."
            )
