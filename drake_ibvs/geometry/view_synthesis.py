"""Intermediate views of the virtual gripper (eq. 8) from a screw analysis."""

from __future__ import annotations

import numpy as np

from drake_ibvs.geometry.knots import knot_points, translation_elation
from drake_ibvs.geometry.screw import ScrewAnalysis, rotation_about_point, screw_power


def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pixels `(..., 2)` of homogeneous points `(..., 4)` through the `(3, 4)` camera P."""
    x = X @ P.T
    return x[..., :2] / x[..., 2:]


def virtual_gripper(
    screw: ScrewAnalysis,
    points: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
    fraction: float,
    along_screw: bool = False,
) -> np.ndarray:
    """X^(k) = T_k H_k X (eq. 8) at `fraction` in [0, 1] of the way: `(M, 4)` points.

    H_k rotates by fraction * theta about the axis through the knot point `start` (G0)
    parallel to the screw axis; T_k translates the rotated knot point onto the knot point a
    `fraction` of the way along the straight line to `end` (Gn). With `along_screw` (a pure
    rotation, whose plane at infinity one motion does not fix) the points follow the screw
    itself instead.
    """
    if along_screw:
        return points @ screw_power(screw, fraction).T
    plane = screw.plane_at_infinity
    Hk = rotation_about_point(screw, start, fraction)
    knot = knot_points(start, end, plane, np.array([fraction]))[0]
    Tk = translation_elation(Hk @ start, knot, plane)
    return points @ (Tk @ Hk).T


def synthesize_views(
    screw: ScrewAnalysis,
    points: np.ndarray,
    knot_index: int,
    knot_goal: np.ndarray,
    fractions: np.ndarray,
    cameras: tuple[np.ndarray, np.ndarray],
    along_screw: bool = False,
) -> np.ndarray:
    """Views `(K, 2, M, 2)` (fraction, left/right, point, pixel) of the virtual grippers.

    `points` `(M, 4)` is the initial reconstruction, `knot_goal` `(4,)` the goal's knot point.
    """
    start = points[knot_index]
    grippers = np.array(
        [virtual_gripper(screw, points, start, knot_goal, f, along_screw) for f in fractions]
    )
    return np.stack([project(cameras[0], grippers), project(cameras[1], grippers)], axis=1)
