"""Checks of the planner's inputs; each failure raises DrakeIbvsError saying what to do."""

from __future__ import annotations

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError

#: Two gripper points closer than this in both images count as the same point.
DUPLICATE_TOLERANCE_PX = 0.5
#: Coordinates beyond this are not pixels of any camera (and squared, they overflow).
MAX_COORDINATE_PX = 1e9


def as_stereo_points(value: object, name: str, num_points: int | None = None) -> np.ndarray:
    """`value` as a finite `(2, M, 2)` float array (left, right; pixels)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise DrakeIbvsError(f"{name} must be numeric pixel coordinates: {error}") from None
    if array.ndim != 3 or array.shape[0] != 2 or array.shape[2] != 2:
        raise DrakeIbvsError(
            f"{name} must have shape (2, M, 2) (left and right image, M points, (u, v) "
            f"pixels); got shape {array.shape}"
        )
    if array.shape[1] == 0:
        raise DrakeIbvsError(f"{name} has no points")
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        side = "left" if bad[0] == 0 else "right"
        raise DrakeIbvsError(f"{name} has a NaN or infinite coordinate ({side} point {bad[1]})")
    if np.max(np.abs(array)) > MAX_COORDINATE_PX:
        bad = np.unravel_index(np.argmax(np.abs(array)), array.shape)
        side = "left" if bad[0] == 0 else "right"
        raise DrakeIbvsError(
            f"{name} has a coordinate of {array[bad]:.3g} ({side} point {bad[1]}), beyond "
            f"{MAX_COORDINATE_PX:.0e} px: the planner takes pixel coordinates"
        )
    if num_points is not None and array.shape[1] != num_points:
        raise DrakeIbvsError(
            f"{name} has {array.shape[1]} points but the initial view has {num_points}: "
            "every view must list the same gripper points in the same order"
        )
    return array


def check_gripper_points(points: np.ndarray, name: str) -> None:
    """At least 5 gripper points, none repeated."""
    num = points.shape[1]
    if num < 5:
        raise DrakeIbvsError(
            f"{name} has {num} gripper points; the projective motion needs at least 5 "
            "(no four coplanar)"
        )
    for side in range(2):
        gaps = np.linalg.norm(points[side][:, None] - points[side][None], axis=2)
        gaps[np.diag_indices(num)] = np.inf
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        if gaps[i, j] < DUPLICATE_TOLERANCE_PX:
            other = np.linalg.norm(points[1 - side][i] - points[1 - side][j])
            if other < DUPLICATE_TOLERANCE_PX:
                raise DrakeIbvsError(
                    f"{name}: gripper points {min(i, j)} and {max(i, j)} are at the same pixel "
                    "in both images; each gripper point must be a distinct physical point"
                )


def check_views(views: int, knot_index: int, num_points: int) -> None:
    """A positive view count and a knot index in range."""
    if isinstance(views, bool) or not isinstance(views, (int, np.integer)) or views < 1:
        raise DrakeIbvsError(f"views must be a positive integer, got {views!r}")
    if (
        isinstance(knot_index, bool)
        or not isinstance(knot_index, (int, np.integer))
        or not 0 <= knot_index < num_points
    ):
        raise DrakeIbvsError(
            f"knot_index must be an integer in [0, {num_points - 1}], got {knot_index!r}"
        )


#: From this many gripper points on, a plane-induced homography that explains both images
#: about as well as F does (within COPLANAR_RATIO x F's epipolar RMS + COPLANAR_FLOOR_PX)
#: marks the points as coplanar. With fewer points the test has too few degrees of freedom
#: to tell parallax from noise, and only exact coplanarity is caught (by the DLT).
COPLANAR_MIN_POINTS = 8
COPLANAR_RATIO = 3.0
COPLANAR_FLOOR_PX = 0.5


def check_not_coplanar(points: np.ndarray, name: str, epipolar_rms_px: float) -> None:
    """Refuse `(2, M, 2)` stereo gripper points that one plane explains (H undetermined)."""
    if points.shape[1] < COPLANAR_MIN_POINTS:
        return
    left, right = points[0], points[1]
    homography, _ = cv2.findHomography(left, right, 0)
    if homography is None:
        return
    mapped = cv2.perspectiveTransform(left[None], homography)[0]
    residual = float(np.sqrt(np.mean(np.sum((mapped - right) ** 2, axis=1))))
    if residual <= COPLANAR_RATIO * epipolar_rms_px + COPLANAR_FLOOR_PX:
        raise DrakeIbvsError(
            f"{name}: the gripper points are (nearly) coplanar — one plane-induced homography "
            f"maps the left image onto the right within {residual:.2f} px (F's epipolar RMS "
            f"is {epipolar_rms_px:.2f} px) — so the projective motion H is not determined; "
            "use gripper points that span three dimensions (no four on one plane)"
        )
