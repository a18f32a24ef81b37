"""Time parameterisation of a planned image path: s*(t) and ds*/dt (pure numpy / SciPy).

The planner (:func:`drake_ibvs.geometry.plan_trajectory`) gives the virtual gripper's views at
any fraction sigma in [0, 1] of the straight 3-D path. This module turns that geometric path
into a reference in time:

* sigma(t) is the minimum-jerk quintic sigma = 10 u^3 - 15 u^4 + 6 u^5, u = (t - t0) / T
  clipped to [0, 1]. Its velocity and acceleration vanish at both ends, so the reference starts
  and stops smoothly, and the feed-forward ds*/dt is continuous (zero before t0 and after
  t0 + T).
* T = max(min_duration, 1.875 L / v_peak): L is the image-space path length (the longest
  path, in pixels, of any of the 2M features, from a dense table of the plan), v_peak the
  nominal peak feature speed. The quintic's peak rate d sigma / du = 1.875 at u = 1/2 is 1.875
  times its average (1), so a feature moving uniformly along its path peaks at v_peak.
* s*(sigma) is a cubic spline through a dense table (default 101 fractions) of the plan's
  views, plus the end-point correction (1 - sigma)(s_initial - view(0)) + sigma (s_goal -
  view(1)): under noise the plan's end views differ slightly from the measured images, and the
  servo must start on the real initial image and end on the real goal image.

Defaults (see :data:`DEFAULT_PEAK_FEATURE_SPEED`, :data:`DEFAULT_MIN_DURATION`):

* v_peak = 40 px/s. The paper's rig (300 x 300 px images, f ~ 360-450 px, gripper ~1 m away)
  turns it into ~0.1 m/s of the gripper at the peak, i.e. ~0.1-0.25 rad/s of the PUMA's
  shoulder and elbow (links ~0.4 m, lever arms 0.4-0.9 m) against their 1 rad/s limit; a
  large task (300-500 mm, 150-200 px of image path) takes 7-10 s, which also keeps a 170 deg
  wrist rotation at a peak of ~0.6 rad/s against the wrist's 2 rad/s. Per 0.1 s camera period
  the features move <= 4 px at the peak, so the tracking error of a lambda = 2 1/s loop stays a
  few pixels with feed-forward (v / lambda = 20 px without), and the on-line Jacobian
  estimate, which sees one period's motion at a time, is not outrun.
* min_duration = 5 s: 50 camera periods, 10 time constants of the lambda = 2 1/s loop, so
  even a short path is tracked rather than stepped through.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from drake_ibvs.errors import DrakeIbvsError

if TYPE_CHECKING:
    from drake_ibvs.geometry.planner import PlanResult

__all__ = [
    "DEFAULT_MIN_DURATION",
    "DEFAULT_PEAK_FEATURE_SPEED",
    "DEFAULT_TABLE_SAMPLES",
    "MIN_JERK_PEAK_RATE",
    "ImageTrajectory",
    "feature_path_lengths",
    "image_path_length",
    "min_jerk",
    "min_jerk_fraction",
    "trajectory_duration",
]

#: max over u of d sigma / du for the minimum-jerk quintic (at u = 1/2): peak / average speed.
MIN_JERK_PEAK_RATE = 1.875
#: v_peak (px/s), the nominal peak speed of the fastest feature (module docstring).
DEFAULT_PEAK_FEATURE_SPEED = 40.0
#: T_min (s), the shortest trajectory (module docstring).
DEFAULT_MIN_DURATION = 5.0
#: Fractions in the dense table of the plan (sigma = 0, 0.01, ..., 1).
DEFAULT_TABLE_SAMPLES = 101


def min_jerk(u: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-jerk quintic and its first two derivatives at normalised time ``u``.

    Args:
        u: scalar or (K,) normalised time; clipped to [0, 1] (constant outside).

    Returns:
        (sigma, d sigma / du, d^2 sigma / du^2), each of ``u``'s shape; the derivatives are 0
        outside (0, 1).
    """
    u = np.asarray(u, dtype=np.float64)
    inside = (u > 0.0) & (u < 1.0)
    c = np.clip(u, 0.0, 1.0)
    sigma = c**3 * (10.0 + c * (-15.0 + 6.0 * c))
    rate = np.where(inside, 30.0 * c**2 * (1.0 - c) ** 2, 0.0)
    accel = np.where(inside, 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c), 0.0)
    return sigma, rate, accel


def min_jerk_fraction(
    t: float | np.ndarray, t0: float, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """sigma(t) and d sigma / dt (1/s) of the quintic starting at ``t0`` lasting ``duration``.

    Args:
        t: scalar or (K,) times (s).
        t0: start time (s).
        duration: T > 0 (s).

    Returns:
        (sigma, sigma_dot), each of ``t``'s shape; sigma = 0 before t0 and 1 after t0 + T.
    """
    if not (np.isfinite(duration) and duration > 0.0):
        raise DrakeIbvsError(f"the trajectory duration must be > 0 (s), got {duration}")
    u = (np.asarray(t, dtype=np.float64) - t0) / duration
    sigma, rate, _ = min_jerk(u)
    return sigma, rate / duration


def feature_path_lengths(samples: np.ndarray) -> np.ndarray:
    """Polyline length (px) of every feature's path through dense samples of a trajectory.

    Args:
        samples: (K, 4M) feature vectors or (K, 2, M, 2) stereo views, K >= 1, in path order.

    Returns:
        (2M,) lengths, left-image points then right-image points.
    """
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim < 2 or samples[0].size % 4 != 0:
        raise DrakeIbvsError(f"samples must be (K, 4M) or (K, 2, M, 2), got shape {samples.shape}")
    points = samples.reshape(len(samples), -1, 2)
    return np.sum(np.linalg.norm(np.diff(points, axis=0), axis=2), axis=0)


def image_path_length(samples: np.ndarray) -> float:
    """L (px): the longest of :func:`feature_path_lengths` (0 for an empty path)."""
    lengths = feature_path_lengths(samples)
    return float(np.max(lengths)) if lengths.size else 0.0


def trajectory_duration(
    path_length_px: float,
    peak_feature_speed: float = DEFAULT_PEAK_FEATURE_SPEED,
    min_duration: float = DEFAULT_MIN_DURATION,
) -> float:
    """T = max(min_duration, 1.875 L / v_peak) (s).

    Args:
        path_length_px: L >= 0, the longest feature path (px).
        peak_feature_speed: v_peak > 0 (px/s).
        min_duration: T_min > 0 (s).
    """
    if not (np.isfinite(path_length_px) and path_length_px >= 0.0):
        raise DrakeIbvsError(f"the path length must be >= 0 (px), got {path_length_px}")
    if not (np.isfinite(peak_feature_speed) and peak_feature_speed > 0.0):
        raise DrakeIbvsError(f"peak_feature_speed must be > 0 (px/s), got {peak_feature_speed}")
    if not (np.isfinite(min_duration) and min_duration > 0.0):
        raise DrakeIbvsError(f"min_duration must be > 0 (s), got {min_duration}")
    return max(float(min_duration), MIN_JERK_PEAK_RATE * float(path_length_px) / peak_feature_speed)


class ImageTrajectory:
    """The time-parameterised reference s*(t) (4M,) of a planned image path.

    s*(t) = S(sigma(t)) + (1 - sigma) d0 + sigma d1, with S the cubic spline (not-a-knot)
    through the table ``samples`` at ``fractions``, d0 = s_initial - samples[0],
    d1 = s_goal - samples[-1] (the end-point correction) and sigma(t) the minimum-jerk
    quintic over [t0, t0 + T]. Before t0 the value is s_initial exactly, from t0 + T on s_goal
    exactly; the rate is 0 outside (t0, t0 + T).

    Args:
        fractions: (K,) strictly increasing, fractions[0] = 0, fractions[-1] = 1, K >= 2.
        samples: (K, 4M) or (K, 2, M, 2) the plan's views at ``fractions`` (pixels, finite).
        s_initial: (4M,) the measured initial image.
        s_goal: (4M,) the goal image.
        t0: start time (s).
        duration: T (s); None: :func:`trajectory_duration` of the corrected table's
            :func:`image_path_length`.
        peak_feature_speed: v_peak (px/s) for the duration rule.
        min_duration: T_min (s) for the duration rule.
    """

    def __init__(
        self,
        fractions: np.ndarray,
        samples: np.ndarray,
        s_initial: np.ndarray,
        s_goal: np.ndarray,
        t0: float = 0.0,
        duration: float | None = None,
        peak_feature_speed: float = DEFAULT_PEAK_FEATURE_SPEED,
        min_duration: float = DEFAULT_MIN_DURATION,
    ) -> None:
        fractions = np.asarray(fractions, dtype=np.float64)
        samples = np.asarray(samples, dtype=np.float64)
        if fractions.ndim != 1 or len(fractions) < 2:
            raise DrakeIbvsError("fractions must be a 1-D array of at least 2 values")
        if fractions[0] != 0.0 or fractions[-1] != 1.0 or np.any(np.diff(fractions) <= 0.0):
            raise DrakeIbvsError("fractions must increase strictly from 0 to 1")
        if len(samples) != len(fractions):
            raise DrakeIbvsError(f"samples has {len(samples)} rows for {len(fractions)} fractions")
        table = samples.reshape(len(fractions), -1)
        n = table.shape[1]
        if n == 0 or n % 4 != 0:
            raise DrakeIbvsError(f"each sample must hold 4M values, got {n}")
        s_initial = np.asarray(s_initial, dtype=np.float64).reshape(-1)
        s_goal = np.asarray(s_goal, dtype=np.float64).reshape(-1)
        for name, value in (("s_initial", s_initial), ("s_goal", s_goal)):
            if value.shape != (n,):
                raise DrakeIbvsError(f"{name} must have {n} entries, got {value.size}")
            if not np.all(np.isfinite(value)):
                raise DrakeIbvsError(f"{name} must be finite (every feature visible)")
        if not np.all(np.isfinite(table)):
            raise DrakeIbvsError("the planned views must be finite")
        if not np.isfinite(t0):
            raise DrakeIbvsError(f"t0 must be finite, got {t0}")

        self._t0 = float(t0)
        self._s_initial = s_initial.copy()
        self._s_goal = s_goal.copy()
        self._offset_initial = s_initial - table[0]
        self._offset_goal = s_goal - table[-1]
        f = fractions[:, None]
        self._fractions = fractions.copy()
        self._table = table + (1.0 - f) * self._offset_initial + f * self._offset_goal
        self._table[0] = s_initial
        self._table[-1] = s_goal
        self._spline = CubicSpline(fractions, self._table, axis=0)
        self._spline_rate = self._spline.derivative()
        # Piecewise-polynomial coefficients for the scalar fast path of value() / rate(): the
        # closed loop asks for one time per camera period, where scipy's generic evaluation
        # costs more than the arithmetic.
        self._breaks = np.ascontiguousarray(self._spline.x)
        self._coefficients = np.ascontiguousarray(np.moveaxis(self._spline.c, 1, 0))
        self._rate_coefficients = np.ascontiguousarray(np.moveaxis(self._spline_rate.c, 1, 0))
        self._path_length = image_path_length(self._table)
        if duration is None:
            duration = trajectory_duration(self._path_length, peak_feature_speed, min_duration)
        if not (np.isfinite(duration) and duration > 0.0):
            raise DrakeIbvsError(f"the trajectory duration must be > 0 (s), got {duration}")
        self._duration = float(duration)

    @classmethod
    def from_plan(
        cls,
        plan: PlanResult,
        s_initial: np.ndarray,
        s_goal: np.ndarray,
        t0: float = 0.0,
        duration: float | None = None,
        peak_feature_speed: float = DEFAULT_PEAK_FEATURE_SPEED,
        min_duration: float = DEFAULT_MIN_DURATION,
        num_samples: int = DEFAULT_TABLE_SAMPLES,
    ) -> ImageTrajectory:
        """The trajectory of ``plan`` sampled at ``num_samples`` uniform fractions in [0, 1].

        Args:
            plan: a :class:`~drake_ibvs.geometry.PlanResult` (its ``synthesize``).
            s_initial, s_goal: (4M,) measured initial and goal images.
            t0, duration, peak_feature_speed, min_duration: as for the constructor.
            num_samples: K >= 2 table rows.
        """
        if int(num_samples) != num_samples or num_samples < 2:
            raise DrakeIbvsError(f"num_samples must be an integer >= 2, got {num_samples}")
        fractions = np.linspace(0.0, 1.0, int(num_samples))
        samples = plan.synthesize(fractions)
        return cls(
            fractions, samples, s_initial, s_goal, t0, duration, peak_feature_speed, min_duration
        )

    # ---- properties

    @property
    def t0(self) -> float:
        """Start time (s)."""
        return self._t0

    @property
    def duration(self) -> float:
        """T (s)."""
        return self._duration

    @property
    def t_end(self) -> float:
        """t0 + T (s)."""
        return self._t0 + self._duration

    @property
    def num_features(self) -> int:
        """4M."""
        return self._table.shape[1]

    @property
    def fractions(self) -> np.ndarray:
        """(K,) the table's fractions."""
        return self._fractions.copy()

    @property
    def samples(self) -> np.ndarray:
        """(K, 4M) the table after the end-point correction (the spline's data)."""
        return self._table.copy()

    @property
    def s_initial(self) -> np.ndarray:
        """(4M,) s*(t) for t <= t0."""
        return self._s_initial.copy()

    @property
    def s_goal(self) -> np.ndarray:
        """(4M,) s*(t) for t >= t0 + T."""
        return self._s_goal.copy()

    @property
    def endpoint_offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """(d0, d1), each (4M,): measured minus planned image at sigma = 0 and sigma = 1."""
        return self._offset_initial.copy(), self._offset_goal.copy()

    @property
    def path_length_px(self) -> float:
        """L (px), the longest feature path of the corrected table."""
        return self._path_length

    # ---- evaluation

    def fraction(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sigma, d sigma / dt) at ``t`` (scalar or (K,)), see :func:`min_jerk_fraction`."""
        return min_jerk_fraction(t, self._t0, self._duration)

    def at_fraction(self, sigma: float | np.ndarray) -> np.ndarray:
        """s* at fraction(s) ``sigma`` in [0, 1]: (4M,) for a scalar, else (K, 4M)."""
        sigma = np.asarray(sigma, dtype=np.float64)
        if np.any((sigma < 0.0) | (sigma > 1.0)):
            raise DrakeIbvsError("sigma must lie in [0, 1]")
        return self._spline(sigma)

    def _scalar_fraction(self, t: float) -> tuple[float, float]:
        """(u, sigma) at a scalar time, u = (t - t0) / T unclipped."""
        u = (float(t) - self._t0) / self._duration
        c = min(max(u, 0.0), 1.0)
        return u, c**3 * (10.0 + c * (-15.0 + 6.0 * c))

    def _piecewise(self, coefficients: np.ndarray, sigma: float) -> np.ndarray:
        """Horner evaluation of one interval of a piecewise polynomial at a scalar sigma."""
        breaks = self._breaks
        i = min(max(int(np.searchsorted(breaks, sigma, side="right")) - 1, 0), len(breaks) - 2)
        dx = sigma - breaks[i]
        c = coefficients[i]
        out = c[0].copy()
        for row in c[1:]:
            out *= dx
            out += row
        return out

    def value(self, t: float | np.ndarray) -> np.ndarray:
        """s*(t) (px): (4M,) for a scalar ``t``, else (K, 4M) for (K,) times."""
        if np.ndim(t) == 0:
            u, sigma = self._scalar_fraction(t)
            if u <= 0.0:
                return self._s_initial.copy()
            if u >= 1.0:
                return self._s_goal.copy()
            return self._piecewise(self._coefficients, sigma)
        t = np.asarray(t, dtype=np.float64)
        u = (t - self._t0) / self._duration
        sigma, _ = self.fraction(t)
        out = np.asarray(self._spline(sigma))
        out[u <= 0.0] = self._s_initial
        out[u >= 1.0] = self._s_goal
        return out

    def rate(self, t: float | np.ndarray) -> np.ndarray:
        """ds*/dt (px/s) = dS/dsigma * dsigma/dt: (4M,) for a scalar ``t``, else (K, 4M)."""
        if np.ndim(t) == 0:
            u, sigma = self._scalar_fraction(t)
            if u <= 0.0 or u >= 1.0:
                return np.zeros(self._table.shape[1])
            sigma_dot = 30.0 * u**2 * (1.0 - u) ** 2 / self._duration
            return self._piecewise(self._rate_coefficients, sigma) * sigma_dot
        sigma, sigma_dot = self.fraction(t)
        return np.asarray(self._spline_rate(sigma)) * sigma_dot[..., None]

    def peak_feature_speed(self, num_times: int = 401) -> float:
        """max over features and ``num_times`` uniform times in [t0, t0 + T] of |d(u, v)/dt|."""
        times = np.linspace(self._t0, self.t_end, int(num_times))
        speeds = np.linalg.norm(self.rate(times).reshape(len(times), -1, 2), axis=2)
        return float(np.max(speeds))
