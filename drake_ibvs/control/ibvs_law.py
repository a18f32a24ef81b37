"""The image-based visual servoing law of Park & Chung (2003), eqs. 10-12 (pure numpy).

Task function (eq. 10)   e = J^+ (s - s*(t)),
velocity law (eq. 11)    q_dot = -lambda e  (+ J^+ ds*/dt, optional feed-forward),
discrete (eq. 12)        q_{k+1} = q_k - lambda dt J^+ (s_k - s*_k),

with s, s* the 4M-vectors [u_L1, v_L1, ..., u_RM, v_RM] (pixels) and J (4M x N) the estimated
image Jacobian. For an exact J and s - s* in its range, s - s* decays as exp(-lambda t); sampled
with period dt and a zero-order hold it decays by (1 - lambda dt) per period.

Pseudo-inverse. J is estimated on line and can be badly conditioned (poor excitation, kinematic
singularities, few visible points). We use damped least squares,
J^+ = (J^T J + mu^2 I)^-1 J^T = V diag(sigma / (sigma^2 + mu^2)) U^T, rather than
``np.linalg.pinv`` with an ``rcond`` cut: DLS is continuous in J (no jump when a singular value
crosses the cut) and bounds the gain of every direction by 1 / (2 mu), so a near-singular
estimate cannot command a huge velocity, while for sigma >> mu it equals the pseudo-inverse to
a relative error (mu / sigma)^2. Image Jacobians are ~1e2-1e3 px/rad, so mu = 1 px/rad changes
the well-conditioned law by < 1e-4. ``damping=0`` gives the plain pseudo-inverse (singular values
below the usual max(shape) * eps * sigma_max are dropped).

Joint limits (:func:`joint_rate_bounds`, :func:`saturate_to_joint_rates`). The command is held
for a period dt; a joint whose next position q + dt q_dot would leave its limits (less a margin)
is held at the velocity that reaches the margin, and the other joints take over its share of
the task (a saturation with re-solve, the simplest of the task-priority schemes; ViSP's
``vpServo`` adds a secondary task in the null space of J, which a 4M x 6 image Jacobian of
rank 6 does not have).

Gain schedule. With pixel noise the command at the goal is J^+ lambda n: the arm jitters about
the goal by an amount that grows with lambda (in the weak directions of J, ~1 / sigma_min rad
per pixel). A :class:`GainSchedule` lowers the gain near the goal only,
lambda(x) = lambda_goal + (lambda - lambda_goal) (1 - exp(-x / x0)) of the RMS image error x,
the form of ViSP's adaptive gain (``vpAdaptiveGain``: lambda(0), lambda(inf) and the slope at 0,
here (lambda - lambda_goal) / x0), used the other way round: a high gain far from the goal, a
low one at it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv

from drake_ibvs.errors import DrakeIbvsError

__all__ = [
    "DEFAULT_DAMPING",
    "DEFAULT_GAIN",
    "DEFAULT_GAIN_ERROR_SCALE_PX",
    "DEFAULT_GAIN_FAR",
    "GainSchedule",
    "PUMA560_MAX_JOINT_VELOCITY",
    "ServoCommand",
    "damped_least_squares",
    "damped_pseudo_inverse",
    "ibvs_joint_velocity",
    "ibvs_joint_velocity_unchecked",
    "ibvs_servo_command",
    "joint_rate_bounds",
    "joint_velocity_limits",
    "saturate_to_joint_rates",
    "scale_to_limits",
]

#: lambda (1/s). At dt = 0.1 s, lambda dt = 0.2: the sampled loop contracts the error by 0.8 per
#: period; with the one-period latency of a sampled feature extractor the loop
#: e_{k+1} = e_k - lambda dt e_{k-1} still has real poles (0.72, 0.28) (needs lambda dt <= 1/4)
#: and is stable up to lambda dt < 1.
DEFAULT_GAIN = 2.0
#: lambda (1/s) far from the goal in the scheduled servo (``GainSchedule``, falling to
#: ``DEFAULT_GAIN`` at the goal): of the gains swept, 3.6-3.9 reproduce the paper's Figs. 7a
#: and 8a (benchmarks/README.md, "simulation.py").
DEFAULT_GAIN_FAR = 3.75
#: x0 (pixels) of the gain schedule: the RMS image error at which the gain has risen 63 % of
#: the way from its value at the goal to its value far from it.
DEFAULT_GAIN_ERROR_SCALE_PX = 10.0
#: mu (pixels / rad) of the damped least-squares pseudo-inverse (module docstring).
DEFAULT_DAMPING = 1.0
#: Conservative PUMA-560-like joint velocity limits (rad/s): 1 rad/s on the arm joints 1-3 (about
#: 0.9 m/s at the 0.9 m reach, the arm's ~1 m/s tool-speed rating), 2 rad/s on the wrist 4-6.
#: Engineering values for simulation, not a datasheet.
PUMA560_MAX_JOINT_VELOCITY: tuple[float, ...] = (1.0, 1.0, 1.0, 2.0, 2.0, 2.0)

_EPS = float(np.finfo(float).eps)


def joint_velocity_limits(
    max_joint_velocity: float | Sequence[float] | np.ndarray | None, num_joints: int
) -> np.ndarray | None:
    """Validate joint velocity limits and broadcast them to shape (num_joints,).

    Args:
        max_joint_velocity: None (no limit), one positive value for all joints, or
            ``num_joints`` positive values (rad/s; ``np.inf`` = no limit on that joint).
        num_joints: N.

    Returns:
        (N,) array of limits, or None.
    """
    if max_joint_velocity is None:
        return None
    if (
        type(max_joint_velocity) is np.ndarray
        and max_joint_velocity.dtype == np.float64
        and max_joint_velocity.shape == (num_joints,)
        and bool(np.all(max_joint_velocity > 0.0))
    ):
        return max_joint_velocity.copy()  # the common case: an already validated array
    limits = np.asarray(max_joint_velocity, dtype=float)
    if limits.ndim > 1 or limits.size not in (1, num_joints):
        raise DrakeIbvsError(
            f"Expected one joint velocity limit or {num_joints}, got {max_joint_velocity}."
        )
    limits = np.broadcast_to(limits.ravel(), (num_joints,)).copy()
    if np.any(np.isnan(limits)) or np.any(limits <= 0.0):
        raise DrakeIbvsError(
            f"Joint velocity limits must be positive (rad/s), got {max_joint_velocity}."
        )
    return limits


def scale_to_limits(q_dot: np.ndarray, limits: np.ndarray | None) -> np.ndarray:
    """Scale the whole joint velocity uniformly so that |q_dot_i| <= limits_i for every i.

    Uniform scaling keeps the direction of q_dot, hence the direction of the commanded feature
    motion J q_dot (clipping joints independently would bend it).

    Args:
        q_dot: (N,) joint velocity (rad/s).
        limits: (N,) positive limits (rad/s) or None.

    Returns:
        (N,) q_dot * min(1, min_i limits_i / |q_dot_i|).
    """
    q_dot = np.asarray(q_dot, dtype=float)
    if limits is None:
        return q_dot
    magnitude = np.abs(q_dot)
    moving = magnitude > 0.0
    if not moving.any():
        return q_dot
    # (no np.errstate: it costs more than the rest of the controller's arithmetic)
    scale = float(np.min(np.asarray(limits, dtype=float)[moving] / magnitude[moving]))
    return q_dot * min(1.0, scale)


def damped_pseudo_inverse(J: np.ndarray, damping: float = DEFAULT_DAMPING) -> np.ndarray:
    """Damped least-squares pseudo-inverse V diag(sigma / (sigma^2 + mu^2)) U^T.

    Args:
        J: (m, N) matrix.
        damping: mu >= 0 (units of J); 0 gives the Moore-Penrose pseudo-inverse.

    Returns:
        (N, m) matrix.
    """
    J = np.asarray(J, dtype=float)
    if damping < 0.0 or not np.isfinite(damping):
        raise DrakeIbvsError(f"The damping must be finite and >= 0, got {damping}.")
    if J.size == 0:
        return np.zeros(J.shape[::-1])
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    tol = max(J.shape) * _EPS * (sigma[0] if sigma.size else 0.0)
    keep = sigma > tol
    factors = np.zeros_like(sigma)
    factors[keep] = sigma[keep] / (sigma[keep] ** 2 + damping**2)
    return (Vt.T * factors) @ U.T


@dataclass(frozen=True)
class GainSchedule:
    """lambda(x) = at_goal + (far - at_goal) (1 - exp(-x / error_scale_px)) (module docstring).

    Attributes:
        far: lambda (1/s) for errors x >> error_scale_px.
        at_goal: lambda (1/s) at zero error.
        error_scale_px: x0 (pixels): at x = x0 the gain is 63 % of the way from at_goal to far.
    """

    far: float
    at_goal: float
    error_scale_px: float

    def __post_init__(self) -> None:
        for name in ("far", "at_goal", "error_scale_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise DrakeIbvsError(f"GainSchedule.{name} must be > 0, got {value}.")

    def __call__(self, error_rms_px: float) -> float:
        """lambda (1/s) at the RMS image error (pixels)."""
        return self.far + (self.at_goal - self.far) * math.exp(-error_rms_px / self.error_scale_px)


def damped_least_squares(
    J: np.ndarray, b: np.ndarray, damping: float = DEFAULT_DAMPING
) -> np.ndarray:
    """x = J^+ b with the damped pseudo-inverse, without forming it.

    For mu > 0 this solves the regularised normal equations (J^T J + mu^2 I) x = J^T b, a
    positive-definite N x N system, by Cholesky (LAPACK ``dposv``: a fraction of the cost of
    the SVD of :func:`damped_pseudo_inverse`, the same x); for mu = 0 it applies the
    Moore-Penrose pseudo-inverse.

    Args:
        J: (m, N) matrix.
        b: (m,) right-hand side.
        damping: mu >= 0 (units of J).

    Returns:
        (N,) solution.
    """
    if damping <= 0.0 or not np.isfinite(damping):
        return damped_pseudo_inverse(J, damping) @ b
    normal = J.T @ J
    normal.flat[:: normal.shape[0] + 1] += damping**2
    _, x, info = dposv(normal, J.T @ b, overwrite_a=True, overwrite_b=True)
    if info != 0:  # not positive definite in floating point: non-finite or huge entries
        return damped_pseudo_inverse(J, damping) @ b
    return x


def ibvs_joint_velocity(
    J: np.ndarray,
    s: np.ndarray,
    s_star: np.ndarray,
    gain: float | GainSchedule = DEFAULT_GAIN,
    s_star_rate: np.ndarray | None = None,
    max_joint_velocity: float | Sequence[float] | np.ndarray | None = None,
    damping: float = DEFAULT_DAMPING,
) -> np.ndarray:
    """Joint velocity command of eqs. 10-12: q_dot = J^+ (-lambda (s - s*) + ds*/dt).

    Only the rows where s, s* and the row of J are all finite are used (an invisible point's
    (u, v) are NaN in s); the pseudo-inverse is the damped one of the visible rows. Non-finite
    entries of ``s_star_rate`` are treated as 0 (no feed-forward on that row). With no usable
    row the command is zero. Finally the vector is scaled uniformly to the per-joint limits.

    Args:
        J: (4M, N) estimated image Jacobian (pixels / rad).
        s: (4M,) current features (pixels), NaN where invisible.
        s_star: (4M,) desired features s*(t) (pixels).
        gain: lambda > 0 (1/s), or a :class:`GainSchedule` of the RMS of the used rows of
            s - s*.
        s_star_rate: (4M,) ds*/dt (pixels/s) for the feed-forward term, or None.
        max_joint_velocity: None, a scalar or (N,) limits (rad/s).
        damping: mu >= 0 of the damped least-squares pseudo-inverse (pixels / rad).

    Returns:
        (N,) joint velocity command (rad/s).
    """
    J = np.asarray(J, dtype=float)
    s = np.asarray(s, dtype=float)
    s_star = np.asarray(s_star, dtype=float)
    if J.ndim != 2 or s.shape != (J.shape[0],) or s_star.shape != s.shape:
        raise DrakeIbvsError(
            f"Expected J (4M, N), s and s* (4M,); got J {J.shape}, s {s.shape}, s* {s_star.shape}."
        )
    if not isinstance(gain, GainSchedule) and not gain > 0.0:
        raise DrakeIbvsError(f"The servo gain must be > 0 (1/s), got {gain}.")
    limits = joint_velocity_limits(max_joint_velocity, J.shape[1])
    rate = None
    if s_star_rate is not None:
        rate = np.asarray(s_star_rate, dtype=float)
        if rate.shape != s.shape:
            raise DrakeIbvsError(f"ds*/dt must have shape {s.shape}, got {rate.shape}.")
    return ibvs_joint_velocity_unchecked(J, s, s_star, gain, rate, limits, damping)


def ibvs_joint_velocity_unchecked(
    J: np.ndarray,
    s: np.ndarray,
    s_star: np.ndarray,
    gain: float | GainSchedule,
    s_star_rate: np.ndarray | None,
    limits: np.ndarray | None,
    damping: float,
) -> np.ndarray:
    """:func:`ibvs_joint_velocity` for a caller that has checked its arguments: float arrays
    of matching shapes, limits from :func:`joint_velocity_limits` (a sampled controller, once
    per period)."""
    if math.isfinite(J.sum() + s.sum() + s_star.sum()):  # every row usable (the common case)
        error = s - s_star
        J_used = J
    else:
        rows = np.isfinite(s) & np.isfinite(s_star) & np.isfinite(J).all(axis=1)
        if not rows.any():
            return np.zeros(J.shape[1])
        error = s[rows] - s_star[rows]  # (r,) pixels
        J_used = J[rows]
    if isinstance(gain, GainSchedule):
        gain = gain(math.sqrt(error @ error / error.size))
    desired_rate = -gain * error  # (r,) pixels/s
    if s_star_rate is not None:
        feedforward = s_star_rate if J_used is J else s_star_rate[rows]
        if not math.isfinite(feedforward.sum()):
            feedforward = np.where(np.isfinite(feedforward), feedforward, 0.0)
        desired_rate = desired_rate + feedforward
    q_dot = damped_least_squares(J_used, desired_rate, damping)
    return scale_to_limits(q_dot, limits)


def joint_rate_bounds(
    q: np.ndarray, joint_limits: np.ndarray, margin: float, period: float
) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities that keep q + period q_dot inside the limits shrunk by ``margin``.

    A joint already beyond a (shrunk) limit may stand still or move back, never further out.

    Args:
        q: (N,) joint positions (rad).
        joint_limits: (N, 2) [lower, upper] (rad).
        margin: distance kept from each limit (rad, >= 0).
        period: the time the command is held (s).

    Returns:
        (lower, upper): (N,) velocity bounds (rad/s), lower <= 0 <= upper.
    """
    lower = np.minimum(0.0, (joint_limits[:, 0] + margin - q) / period)
    upper = np.maximum(0.0, (joint_limits[:, 1] - margin - q) / period)
    return lower, upper


def saturate_to_joint_rates(
    J: np.ndarray,
    desired_rate: np.ndarray,
    q_dot: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    damping: float = DEFAULT_DAMPING,
) -> tuple[np.ndarray, np.ndarray]:
    """Clamp the joints that leave [lower, upper] and give their share of the task to the rest.

    Each joint whose velocity is outside its bounds is fixed at the bound it crosses; the free
    joints solve the damped least-squares task J_free q_free = desired_rate - J_fixed q_fixed
    again, until no free joint leaves its bounds (at most N rounds). The feature motion then
    stays as close to the desired one as the free joints allow, unlike a uniform scaling
    (which would stop every joint when one reaches its limit) or a plain clip (which would
    bend the motion and leave the other joints unaware).

    Args:
        J: (r, N) the Jacobian rows in use.
        desired_rate: (r,) the wanted feature velocity (pixels/s).
        q_dot: (N,) the unconstrained solution.
        lower, upper: (N,) velocity bounds (rad/s) with lower <= 0 <= upper.
        damping: mu of the re-solves.

    Returns:
        (q_dot, bound): (N,) the command and (N,) bool, the joints held at a bound.
    """
    q_dot = np.asarray(q_dot, dtype=float)
    bound = np.zeros(q_dot.shape, dtype=bool)
    fixed_rate = np.zeros_like(q_dot)
    for _ in range(q_dot.size):
        out = ~bound & ((q_dot < lower) | (q_dot > upper))
        if not out.any():
            break
        fixed_rate[out] = np.clip(q_dot[out], lower[out], upper[out])
        bound |= out
        q_dot = fixed_rate.copy()
        free = ~bound
        if free.any():
            rest = desired_rate - J[:, bound] @ fixed_rate[bound]
            q_dot[free] = damped_least_squares(J[:, free], rest, damping)
    return q_dot, bound


@dataclass(frozen=True)
class ServoCommand:
    """The command of :func:`ibvs_servo_command` and what shaped it.

    Attributes:
        q_dot: (N,) joint velocity (rad/s).
        min_singular_value: the smallest singular value of the Jacobian rows used
            (pixels/rad; NaN when not asked for or no row was usable).
        limited: (N,) bool, the joints a position limit held.
    """

    q_dot: np.ndarray
    min_singular_value: float
    limited: np.ndarray


def ibvs_servo_command(
    J: np.ndarray,
    s: np.ndarray,
    s_star: np.ndarray,
    gain: float | GainSchedule,
    s_star_rate: np.ndarray | None,
    limits: np.ndarray | None,
    damping: float,
    rate_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    singular_values: bool = False,
) -> ServoCommand:
    """:func:`ibvs_joint_velocity_unchecked` with joint-position limits and a conditioning
    report.

    The damped law bounds the command near a singularity: |q_dot| <= |desired rate| / (2 mu)
    whatever the smallest singular value (module docstring).

    Args:
        J, s, s_star, gain, s_star_rate, limits, damping: as
            :func:`ibvs_joint_velocity_unchecked` (checked arrays).
        rate_bounds: (lower, upper) of :func:`joint_rate_bounds`, or None (no position limit).
        singular_values: report the smallest singular value of the rows used.
    """
    n = J.shape[1]
    rows = np.isfinite(s) & np.isfinite(s_star) & np.isfinite(J).all(axis=1)
    if not rows.any():
        return ServoCommand(np.zeros(n), math.nan, np.zeros(n, dtype=bool))
    all_rows = bool(rows.all())
    J_used = J if all_rows else J[rows]
    error = s - s_star if all_rows else s[rows] - s_star[rows]
    if isinstance(gain, GainSchedule):
        gain = gain(math.sqrt(error @ error / error.size))
    desired_rate = -gain * error
    if s_star_rate is not None:
        feedforward = s_star_rate if all_rows else s_star_rate[rows]
        desired_rate = desired_rate + np.where(np.isfinite(feedforward), feedforward, 0.0)
    q_dot = damped_least_squares(J_used, desired_rate, damping)
    limited = np.zeros(n, dtype=bool)
    if rate_bounds is not None:
        q_dot, limited = saturate_to_joint_rates(
            J_used, desired_rate, q_dot, rate_bounds[0], rate_bounds[1], damping
        )
    sigma_min = math.nan
    if singular_values:
        sigma_min = float(np.linalg.svd(J_used, compute_uv=False)[-1])
    return ServoCommand(scale_to_limits(q_dot, limits), sigma_min, limited)
