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

__all__ = [
    "DEFAULT_EXPLORATION_AMPLITUDE",
    "REEXPLORING_TO_REFIT",
    "REEXPLORING_TO_RESTART",
    "ExplorationSchedule",
    "Reexploration",
    "inward_move_signs",
]

#: a (rad), see the module docstring.
DEFAULT_EXPLORATION_AMPLITUDE = 0.1
#: The controller's ``reexploring`` flag while a re-exploration runs: after a lost track the
#: estimator fits J to the new moves; after a stall or a reset it learns J again from its
#: initial value, as the run began (:class:`Reexploration`).
REEXPLORING_TO_REFIT = 1.0
REEXPLORING_TO_RESTART = 2.0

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


def inward_move_signs(
    s: np.ndarray,
    jacobian: np.ndarray,
    amplitude_rad: float,
    image_upper: np.ndarray,
    safety: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the direction of the out move that keeps the points seen further inside the
    images, as the estimated J predicts it.

    A re-exploration near the image border moves the LEDs by tens of pixels per joint; moving
    each joint out the other way round costs the fit nothing (it uses the measured dq), and
    the images are usually roomier on one side. J is an estimate, often short of the true map
    (partial Broyden steps), hence the ``safety`` factor on its prediction.

    Args:
        s: (4M,) features (px), NaN where not seen.
        jacobian: (4M, N) the estimated J (px/rad).
        amplitude_rad: a, the move of each joint (rad).
        image_upper: (4M,) the width or height of the image of each coordinate (px); the
            lower bound is 0.
        safety: the factor on the predicted image motion.

    Returns:
        (signs, room): (N,) +1 or -1 per joint, and (N,) the least distance (px) from a
        border that the predicted out pose keeps with that sign (negative: outside).
    """
    seen = np.isfinite(s)
    if not seen.any():
        n = jacobian.shape[1]
        return np.ones(n), np.full(n, np.inf)
    x = s[seen][:, None]  # (S, 1)
    upper = image_upper[seen][:, None]
    motion = safety * amplitude_rad * jacobian[seen]  # (S, N)
    out_poses = (x + motion, x - motion)  # (S, N) each: the + and the - move
    rooms = [np.minimum(pose, upper - pose).min(axis=0) for pose in out_poses]
    signs = np.where(rooms[1] > rooms[0], -1.0, 1.0)
    return signs, np.maximum(rooms[0], rooms[1])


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

    A J wrong along a direction that moves the image little shows another way: s*(t) has
    reached the goal and the arm stops short of it, with an error a few pixels over the noise,
    because the servo barely moves along that direction. When s* has stood still for
    ``stall_time_s``, the RMS of s - s* has averaged over ``stall_error_px`` in that time and
    has not fallen (its newer half averages over 0.9 of its older half), the moves run again
    too, and the estimator learns J again from its initial value, as the run began, instead
    of fitting it to the moves (benchmarks/README.md, "faults.py").

    Attributes:
        tracking_error_px: RMS of s - s*(t) (pixels) that starts a re-exploration (> 0), or
            None: the tracking error starts none.
        max_count: at most this many per task (>= 1), whichever test starts them.
        min_interval_s: the servo runs at least this long between two (s, >= 0).
        stall_error_px: the RMS of s - s* (pixels, > 0), averaged over ``stall_time_s`` with
            s* at rest, that starts one, or None: never.
        stall_time_s: the window of the stall test (s, > 0).
    """

    tracking_error_px: float | None = 25.0
    max_count: int = 2
    min_interval_s: float = 2.0
    stall_error_px: float | None = None
    stall_time_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("tracking_error_px", "stall_error_px"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0.0):
                raise DrakeIbvsError(
                    f"Reexploration.{name} must be > 0 (pixels) or None, got {value}."
                )
        if not (np.isfinite(self.stall_time_s) and self.stall_time_s > 0.0):
            raise DrakeIbvsError(
                f"Reexploration.stall_time_s must be > 0 (s), got {self.stall_time_s}."
            )
        if int(self.max_count) != self.max_count or self.max_count < 1:
            raise DrakeIbvsError(
                f"Reexploration.max_count must be a positive integer, got {self.max_count}."
            )
        if not (np.isfinite(self.min_interval_s) and self.min_interval_s >= 0.0):
            raise DrakeIbvsError(
                f"Reexploration.min_interval_s must be >= 0 (s), got {self.min_interval_s}."
            )
