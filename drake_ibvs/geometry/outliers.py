"""Gripper points that do not move with the others, found from the pixels alone.

A tracked point that slips to another feature between the poses (real trackers do this;
benchmarks/README.md, "Slipped tracks and refuted priors") is not part of the rigid
gripper, and a least-squares fit of the motion bends to explain it.
The test is projective, so it needs no camera model: for a motion H_j of pose 0 to pose j,
a point of the rigid gripper is one 3-D point X seen by the 2J cameras P, P', P H_j, P' H_j;
its residual is the largest pixel error of the best such X (a linear triangulation). The
motions come from a consensus of small samples (MSAC, Torr & Zisserman 2000: the sample
whose DLT motions leave the smallest truncated cost), refitted on the points it explains.
A point is inconsistent when its residual exceeds :data:`OUTLIER_SIGMAS` times the image
noise the planner sees (F's epipolar RMS,
:func:`~drake_ibvs.geometry.degeneracy.noise_level_px`).
"""

from __future__ import annotations

import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.degeneracy import noise_level_px
from drake_ibvs.geometry.motion import estimate_motion_linear
from drake_ibvs.geometry.reconstruction import Reconstruction

#: A point is inconsistent when its residual exceeds this many noise standard deviations.
OUTLIER_SIGMAS = 8.0
#: The test needs this many gripper points: the DLT takes 5 (H's 15 degrees of
#: freedom), and with few more every point is in most samples.
MIN_POINTS = 8
#: If more than this fraction of the points are inconsistent, the pixels do not fit the
#: model (a lens distortion, a non-rigid gripper), and no point is singled out.
MAX_OUTLIER_FRACTION = 0.25
#: Random samples of :data:`SAMPLE_SIZE` points; the generator is seeded, so a plan is
#: reproducible. Five points are the DLT's minimum, which fits any five exactly and leaves
#: the others at the mercy of the noise; six overdetermine it. 100 samples of 6 all miss the
#: points of a gripper with 25 % inconsistent ones with probability (1 - 0.75^6)^100 ~ 1e-8.
SAMPLES = 100
SAMPLE_SIZE = 6
SEED = 0


def rigid_residuals_px(
    cameras: tuple[np.ndarray, np.ndarray], images: np.ndarray, motions: np.ndarray
) -> np.ndarray:
    """`(..., M)` each point's largest pixel error if it moves by `motions` `(..., J - 1, 4, 4)`.

    `images` `(J, 2, M, 2)` pixels at every pose (left, right), `cameras` the `(3, 4)` P,
    P' of the frame the motions are in. Every point is triangulated linearly from the 2J
    cameras P H_j, P' H_j (H_0 = I) and reprojected.
    """
    P, P2 = cameras
    motions = np.asarray(motions, dtype=float)
    eye = np.broadcast_to(np.eye(4), motions.shape[:-3] + (1, 4, 4))
    motions = np.concatenate([eye, motions], axis=-3)  # (..., J, 4, 4)
    projections = np.stack([P @ motions, P2 @ motions], axis=-3)  # (..., J, 2, 3, 4)
    pixels = images[..., None]  # (J, 2, M, 2, 1)
    cams = projections[..., None, :, :]  # (..., J, 2, 1, 3, 4)
    rows = pixels * cams[..., 2:, :] - cams[..., :2, :]  # (..., J, 2, M, 2, 4)
    rows = np.moveaxis(rows, -3, -5)  # (..., M, J, 2, 2, 4)
    design = rows.reshape(rows.shape[:-4] + (-1, 4))  # (..., M, 4J, 4)
    design = design / np.linalg.norm(design, axis=-1, keepdims=True)
    points = np.linalg.eigh(np.swapaxes(design, -1, -2) @ design)[1][..., 0]  # null vector
    seen = np.einsum("...jcab,...mb->...jcma", projections, points)  # (..., J, 2, M, 3)
    error = np.linalg.norm(seen[..., :2] / seen[..., 2:] - images, axis=-1)  # (..., J, 2, M)
    return error.max(axis=(-3, -2))


def _motions(poses: np.ndarray, points: np.ndarray) -> np.ndarray | None:
    """`(J - 1, 4, 4)` DLT motions (eq. 1) of the gripper `points` from pose 0 to every other
    pose of `poses` `(J, M, 4)`, or None where they do not determine one."""
    try:
        return np.array([estimate_motion_linear(poses[0, points], X[points]) for X in poses[1:]])
    except DrakeIbvsError:
        return None


def _residuals(recon: Reconstruction, motions: np.ndarray) -> np.ndarray:
    """:func:`rigid_residuals_px` of `motions` `(..., J - 1, 4, 4)`, inf where not finite."""
    with np.errstate(divide="ignore", invalid="ignore"):
        residuals = rigid_residuals_px(recon.cameras, recon.images, motions)
    return np.where(np.isfinite(residuals), residuals, np.inf)


def inconsistent_points(recon: Reconstruction) -> tuple[np.ndarray, np.ndarray]:
    """Which gripper points do not move rigidly with the others, and every point's residual.

    Returns `(M,)` booleans (True: inconsistent) and `(M,)` residuals (px) under the
    consensus motions. All False when there are fewer than :data:`MIN_POINTS` points or more
    than :data:`MAX_OUTLIER_FRACTION` of them would be singled out.
    """
    poses = recon.poses
    count = poses.shape[1]
    if count < MIN_POINTS:
        return np.zeros(count, dtype=bool), np.zeros(count)
    threshold = OUTLIER_SIGMAS * noise_level_px(recon)
    rng = np.random.default_rng(SEED)
    samples = np.argsort(rng.random((SAMPLES, count)), axis=1)[:, :SAMPLE_SIZE]
    candidates = [H for H in (_motions(poses, sample) for sample in samples) if H is not None]
    if not candidates:
        return np.zeros(count, dtype=bool), np.zeros(count)
    residuals = _residuals(recon, np.array(candidates))  # (S, M)
    cost = np.minimum(residuals, threshold) ** 2
    residuals = residuals[np.argmin(cost.sum(axis=1))]  # (M,) under the best sample
    consistent = residuals <= threshold
    for _ in range(2):  # refit on the points the consensus explains
        if consistent.sum() < SAMPLE_SIZE:
            break
        refit = _motions(poses, np.flatnonzero(consistent))
        if refit is None:
            break
        residuals = _residuals(recon, refit)
        consistent = residuals <= threshold
    outliers = ~consistent
    if outliers.sum() > MAX_OUTLIER_FRACTION * count:
        return np.zeros(count, dtype=bool), residuals
    return outliers, residuals
