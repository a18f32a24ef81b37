"""Projective reconstruction of image correspondences from two cameras."""

from __future__ import annotations

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError


def _common_similarity(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`(3, 3)` similarities T, T' centring each image's `(M, 2)` points, one common scale.

    One scale for both images keeps the sum of squared corrections (what the optimal
    correction minimises) the same function up to a factor, so the corrected points are
    unchanged; the centring keeps its sixth-degree polynomial well conditioned at any offset.
    """
    c1, c2 = left.mean(axis=0), right.mean(axis=0)
    spread = np.mean(np.r_[np.linalg.norm(left - c1, axis=1), np.linalg.norm(right - c2, axis=1)])
    scale = np.sqrt(2.0) / spread if spread > 0 else 1.0
    T1 = np.array([[scale, 0, -scale * c1[0]], [0, scale, -scale * c1[1]], [0, 0, 1.0]])
    T2 = np.array([[scale, 0, -scale * c2[0]], [0, scale, -scale * c2[1]], [0, 0, 1.0]])
    return T1, T2


def correct_matches(
    F: np.ndarray, left: np.ndarray, right: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`(M, 2)` correspondences moved onto their epipolar lines (Hartley & Sturm, optimal).

    `cv2.correctMatches` in centred, scaled coordinates (:func:`_common_similarity`), mapped
    back to pixels: in raw pixels far from the origin its polynomial root finder fails.
    """
    T1, T2 = _common_similarity(left, right)
    F_normalised = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
    F_normalised /= np.linalg.norm(F_normalised)
    scale = T1[0, 0]
    shift1, shift2 = T1[:2, 2], T2[:2, 2]
    try:
        new_left, new_right = cv2.correctMatches(
            F_normalised, (left * scale + shift1)[None], (right * scale + shift2)[None]
        )
    except cv2.error as error:
        raise DrakeIbvsError(
            "the correspondences could not be moved onto their epipolar lines (the optimal "
            f"triangulation failed: {str(error).strip().splitlines()[-1]}); check that the "
            "pixel coordinates are correct and of a sensible size"
        ) from None
    return (new_left[0] - shift1) / scale, (new_right[0] - shift2) / scale


def triangulate(
    P: np.ndarray,
    P2: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    F: np.ndarray | None = None,
) -> np.ndarray:
    """Linear (DLT) triangulation of `(M, 2)` pixel correspondences into `(M, 4)` points.

    With `F`, the correspondences are first moved onto their epipolar lines by the optimal
    correction of Hartley & Sturm (:func:`correct_matches`). Each output row has unit norm and
    its sign is chosen so that its projective depth in the first camera is positive.
    """
    left = np.ascontiguousarray(left, dtype=np.float64)
    right = np.ascontiguousarray(right, dtype=np.float64)
    if F is not None:
        left, right = correct_matches(F, left, right)
    X = cv2.triangulatePoints(P, P2, left.T, right.T).T
    return orient_by_first_camera(P, X / np.linalg.norm(X, axis=1, keepdims=True))


def orient_by_first_camera(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Flip the sign of `(M, 4)` homogeneous points so that (P X)_3 > 0 for every point.

    A projective reconstruction of points in front of a camera has one consistent sign of
    this depth; fixing it makes all points lie on one side of the (unknown) plane at infinity.
    """
    depth = X @ P[2]
    return X * np.where(depth < 0, -1.0, 1.0)[:, None]
