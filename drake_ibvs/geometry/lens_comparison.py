"""Plans with and without the lens model of the same pixels: a common start, and a comparison.

With the image size, the planner removes a radial lens (:mod:`~drake_ibvs.geometry.
distortion`) before planning, and plans the raw pixels as well. The two reconstructions
are of the same gripper points, so a 3-D projective map takes the one to the other, and the
lens-free plan's plane at infinity to a start for the lens plan's search
(:func:`transfer_plane`): a planar gripper leaves that search without scores (an affine
motion of planar points is not determined by one pose pair), and the lens makes the board
planar again. The plans are then compared (:func:`compare_lens_plans`).
"""

from __future__ import annotations

import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.bundle_estimator import POOR_FIT_RATIO
from drake_ibvs.geometry.degeneracy import NOISE_FLOOR_PX
from drake_ibvs.geometry.motion import estimate_motion_linear


def transfer_plane(
    source_poses: np.ndarray, target_poses: np.ndarray, plane: np.ndarray
) -> np.ndarray | None:
    """`plane` `(4,)` of the source reconstruction in the frame of the target's, or None.

    `source_poses`, `target_poses` `(J, M, 4)`: the same gripper points in both frames
    (finite w). The map T with X_target ~ T X_source is their 4x4 DLT over every pose
    (points of one planar pose fix it only with others), and a plane maps by T^-T. None
    where the points do not fix T (all on one plane) or T is singular.
    """
    try:
        T = estimate_motion_linear(source_poses.reshape(-1, 4), target_poses.reshape(-1, 4))
        mapped = np.linalg.solve(T.T, plane)
    except (DrakeIbvsError, np.linalg.LinAlgError):
        return None
    norm = np.linalg.norm(mapped)
    return mapped / norm if np.isfinite(norm) and norm > 0 else None


#: The plans with and without the lens model disagree when their rotation angles differ by
#: more than this many standard deviations of the difference (two-sided 99 %).
DISAGREEMENT_Z = 2.576


def fit_ratio(plan) -> float:
    """A plan's fit residual in units of its image noise: the bundle's RMS over every pose
    (else eq. 13's RMS) over F's epipolar RMS (floored at :data:`~drake_ibvs.geometry.
    degeneracy.NOISE_FLOOR_PX`: exact images); about 1 where the camera model holds."""
    rms = plan._estimate.fit_rms_px
    if not np.isfinite(rms):
        rms = plan.reprojection_rms_px
    return float(rms / max(plan.epipolar_rms_px, NOISE_FLOOR_PX))


def compare_lens_plans(lens, lens_free, distortion: float) -> tuple[bool, list[str]]:
    """Which plan to keep, the lens model's (True) or the pinhole's, and the warnings.

    `lens`, `lens_free`: :class:`~drake_ibvs.geometry.planner.PlanResult` of the pixels with
    the division model `distortion` removed and of the raw pixels (None where that was
    refused). The lens plan is kept unless its fit is poor (above the bundle's
    :data:`~drake_ibvs.geometry.bundle_estimator.POOR_FIT_RATIO` times the noise) and worse
    than the pinhole plan's, in units of each one's noise (:func:`fit_ratio`): then its search
    missed, and the pinhole plan, whose camera model is only the lens-free approximation, is
    the better supported. Where both are kept apart by more than :data:`DISAGREEMENT_Z` standard
    deviations (noisy images), the plan depends on the lens model, and a warning says so;
    but a pinhole plan with a poor fit and a lens plan with a good one disagree as expected:
    the lens explains the pixels, and no warning is given.
    """
    if lens_free is None:
        return True, []
    lens_fit, free_fit = fit_ratio(lens), fit_ratio(lens_free)
    angles = np.rad2deg([lens.rotation_angle, lens_free.rotation_angle])
    if lens_fit > POOR_FIT_RATIO and lens_fit > free_fit:
        return False, [
            f"with the lens model (division k = {distortion:.3f}) the best fit found leaves "
            f"{lens_fit:.1f} times the image noise, more than the pinhole model's "
            f"{free_fit:.1f}: the lens-model plan ({angles[0]:.1f} deg) is not supported, and "
            f"this plan ({angles[1]:.1f} deg) ignores the lens, so its views may be off by "
            "the lens's error; give extra_poses or calibration points farther out in the image"
        ]
    if free_fit > POOR_FIT_RATIO and lens_fit <= POOR_FIT_RATIO:
        return True, []
    spread = np.rad2deg(np.hypot(lens.rotation_angle_sd, lens_free.rotation_angle_sd))
    gap = abs(angles[0] - angles[1])
    noisy = min(lens.epipolar_rms_px, lens_free.epipolar_rms_px) > NOISE_FLOOR_PX
    if noisy and np.isfinite(spread) and gap > DISAGREEMENT_Z * spread:
        return True, [
            f"the plan depends on the lens model: with it (division k = {distortion:.3f}) the "
            f"gripper turns by {angles[0]:.1f} deg, without it by {angles[1]:.1f} deg, "
            f"{gap / spread:.1f} standard deviations apart, and both fit the pixels (within "
            f"{max(lens_fit, free_fit):.1f} times the image noise): the views may be far off; "
            "give extra_poses or gripper points farther off a plane"
        ]
    return True, []
