"""Metrics of a servoing run and of a plan, from arrays (pure numpy; imports no system or
diagram).

Feature vectors s are (4M,) ``[u_L1, v_L1, ..., u_LM, v_LM, u_R1, ..., v_RM]`` pixels (NaN where
a point is not seen); stacks of them are (K, 4M).
"""

from __future__ import annotations

from itertools import permutations

import numpy as np

__all__ = [
    "eigenvalue_deviation",
    "image_error_rms",
    "in_image",
    "max_joint_error",
    "pose_error",
    "segment_distance",
    "split_stereo",
]


def image_error_rms(s: np.ndarray, s_goal: np.ndarray) -> np.ndarray | float:
    """RMS over the finite coordinates of s - s_goal (px).

    Args:
        s: (4M,) or (K, 4M) features.
        s_goal: (4M,) goal features.

    Returns:
        float for (4M,) input, else (K,); NaN where no coordinate is finite.
    """
    d = np.asarray(s, dtype=float) - np.asarray(s_goal, dtype=float)
    finite = np.isfinite(d)
    count = finite.sum(axis=-1)
    sq = np.where(finite, d, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(sq.sum(axis=-1) / count)
    rms = np.where(count > 0, rms, np.nan)
    return float(rms) if np.ndim(rms) == 0 else rms


def max_joint_error(q: np.ndarray, q_goal: np.ndarray) -> float:
    """max_i |q_i - q_goal_i| (rad) of a (6,) joint vector, each difference wrapped to
    [-pi, pi]: revolute joints 2 pi apart are at the same angle."""
    difference = np.asarray(q, dtype=float) - np.asarray(q_goal, dtype=float)
    return float(np.max(np.abs(np.remainder(difference + np.pi, 2.0 * np.pi) - np.pi)))


def pose_error(X: np.ndarray, X_goal: np.ndarray) -> tuple[float, float]:
    """(distance, rotation angle in rad) between two poses (4, 4).

    The measure of a visual task: the PUMA reaches one gripper pose with several joint vectors
    (near the wrist singularity q5 = 0, joints 4 and 6 trade off), so a run can match the goal
    image while ``max_joint_error`` is large.
    """
    X, X_goal = np.asarray(X, dtype=float), np.asarray(X_goal, dtype=float)
    distance = float(np.linalg.norm(X[:3, 3] - X_goal[:3, 3]))
    cos_angle = (np.trace(X[:3, :3].T @ X_goal[:3, :3]) - 1.0) / 2.0
    return distance, float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))


def segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Euclidean distance of points (K, 3) from the segment start-end (3,) each.

    The distance to the closest point of the segment (clamped to its ends), so a point that
    overshoots the goal counts by how far it is from the goal.

    Returns:
        (K,) distances in the points' unit.
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(start, dtype=float)
    d = np.asarray(end, dtype=float) - a
    length2 = float(d @ d)
    if length2 == 0.0:
        return np.linalg.norm(p - a, axis=1)
    u = np.clip((p - a) @ d / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * d), axis=1)


def in_image(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """Whether image points (..., 2) lie on the sensor: -0.5 <= u < W - 0.5, same for v.

    NaN points are not in the image.
    """
    uv = np.asarray(uv, dtype=float)
    u, v = uv[..., 0], uv[..., 1]
    with np.errstate(invalid="ignore"):
        return (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)


def split_stereo(s: np.ndarray) -> np.ndarray:
    """(..., 4M) feature vectors as (..., 2, M, 2): camera, point, (u, v)."""
    s = np.asarray(s, dtype=float)
    m = s.shape[-1] // 4
    return s.reshape(*s.shape[:-1], 2, m, 2)


_PERMUTATIONS = np.array(list(permutations(range(4))))  # (24, 4)


def eigenvalue_deviation(H: np.ndarray, theta: float) -> tuple[float, bool]:
    """Distance of det-normalised H's eigenvalues from the ideal {1, 1, e^{+-i theta}} (the
    measure of the paper's Table I).

    H (4, 4) is scaled to |det H| = 1 (H / |det H|^(1/4)) and its sign chosen so that
    tr H >= 0; the deviation is the RMS |lambda - mu| of the best matching of the four
    eigenvalues lambda to the four ideal ones mu (min over the 24 assignments).

    Returns:
        (deviation, det_negative): det_negative if det H < 0 (not conjugate to a
        displacement); the deviation is NaN for a singular H.
    """
    H = np.asarray(H, dtype=float)
    det = float(np.linalg.det(H))
    if not np.isfinite(det) or det == 0:
        return float("nan"), False
    Hn = H / abs(det) ** 0.25
    if np.trace(Hn) < 0:
        Hn = -Hn
    lam = np.linalg.eigvals(Hn)
    mu = np.array([1, 1, np.exp(1j * theta), np.exp(-1j * theta)])
    deviation = np.sqrt((np.abs(lam[_PERMUTATIONS] - mu) ** 2).mean(axis=1)).min()
    return float(deviation), det < 0
