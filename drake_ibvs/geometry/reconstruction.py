"""Weak calibration and projective reconstruction of every stereo view of a plan (§II-A)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from drake_ibvs.geometry.epipolar import (
    canonical_cameras,
    estimate_fundamental,
    symmetric_epipolar_distance,
)
from drake_ibvs.geometry.projective_frame import frame_with_finite_points, separating_plane
from drake_ibvs.geometry.triangulation import triangulate

#: Calibration points farther from their epipolar lines than this multiple of the median
#: distance (and than the floor, px) are treated as outliers.
INLIER_DISTANCE = 5.0
INLIER_FLOOR_PX = 1.0


@dataclass(frozen=True)
class Reconstruction:
    """Cameras and gripper points in one projective frame with all points at finite w.

    Attributes:
        F: `(3, 3)` fundamental matrix.
        cameras: `(P, P')`, each `(3, 4)`, in the working frame.
        frame: `(4, 4)` orthogonal G from the canonical frame of F to the working frame
            (X_working = G X_canonical; P_working = P_canonical G^T).
        poses: `(J, M, 4)` gripper points at every pose: initial, goal, then extra poses.
        images: `(J, 2, M, 2)` the measured pixels of those points.
        epipolar_rms_px: RMS symmetric epipolar distance of all correspondences under F.
        scene_correspondences: `(2, N, 2)` the calibration correspondences consistent with F.
    """

    F: np.ndarray
    cameras: tuple[np.ndarray, np.ndarray]
    frame: np.ndarray
    poses: np.ndarray
    images: np.ndarray
    epipolar_rms_px: float
    scene_correspondences: np.ndarray

    @cached_property
    def scene_points(self) -> np.ndarray:
        """`(N, 4)` the consistent calibration points, signed like the gripper points
        (positive projective depth in the first camera). The plane at infinity has every one
        of them, and every gripper point, on the same side: the reconstruction it gives is
        quasi-affine (Hartley 1998, "Chirality"). Triangulated on first use: only the
        bundle adjustment needs them, and the optimal correction costs ~55 us per point."""
        left, right = self.scene_correspondences
        if left.shape[0] == 0:
            return np.zeros((0, 4))
        return triangulate(*self.cameras, left, right, self.F)


def reconstruct(
    images: np.ndarray,
    calibration: np.ndarray | None,
    fundamental_method: str = "8point",
    optimal_triangulation: bool = True,
) -> Reconstruction:
    """F from all correspondences, then the gripper points at every pose.

    `images` `(J, 2, M, 2)`: the gripper at J >= 2 poses (initial, goal, extra poses);
    `calibration` `(2, N, 2)` further correspondences for F (the paper used 31 in all).
    """
    left = images[:, 0].reshape(-1, 2)
    right = images[:, 1].reshape(-1, 2)
    if calibration is not None:
        left = np.vstack([calibration[0], left])
        right = np.vstack([calibration[1], right])
    F = estimate_fundamental(left, right, fundamental_method)
    P, P2 = canonical_cameras(F)
    num_poses, _, num_points, _ = images.shape
    X = triangulate(
        P,
        P2,
        images[:, 0].reshape(-1, 2),
        images[:, 1].reshape(-1, 2),
        F if optimal_triangulation else None,
    )
    G = frame_with_finite_points(separating_plane(X))
    poses = (X @ G.T).reshape(num_poses, num_points, 4)
    epipolar = symmetric_epipolar_distance(F, left, right)
    scene = np.zeros((2, 0, 2))
    if calibration is not None:
        # Outliers (a robust F ignores them) may land anywhere: only consistent points count.
        limit = max(INLIER_DISTANCE * np.median(epipolar), INLIER_FLOOR_PX)
        scene = calibration[:, epipolar[: calibration.shape[1]] <= limit]
    return Reconstruction(
        F=F,
        cameras=(P @ G.T, P2 @ G.T),
        frame=G,
        poses=poses,
        images=images,
        epipolar_rms_px=float(np.sqrt(np.mean(epipolar**2))),
        scene_correspondences=scene,
    )
