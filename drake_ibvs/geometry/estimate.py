"""What a motion estimator returns, and the estimators every other one builds on."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.motion import estimate_motion_linear
from drake_ibvs.geometry.reconstruction import Reconstruction
from drake_ibvs.geometry.screw import analyse_screw, normalize_motion

if TYPE_CHECKING:
    from drake_ibvs.geometry.uncertainty import PlanUncertainty


@dataclass(frozen=True)
class MotionEstimate:
    """What an estimator returns, in the reconstruction's working frame.

    Attributes:
        H: `(4, 4)` projective motion from the initial to the goal pose.
        points: `(M, 4)` initial gripper points to synthesise from.
        goal_points: `(M, 4)` goal gripper points (their knot point ends the line).
        cameras: `(P, P')` the cameras to project the views with.
        plane_at_infinity: `(4,)` when the estimator determines it, else None (it is then
            read from H's eigenvectors).
        warnings: what the caller should know about this estimate.
        uncertainty: for estimators that know their covariance, a function of the views'
            `(K,)` fractions and the knot index that returns their
            :class:`~drake_ibvs.geometry.uncertainty.PlanUncertainty`; else None.
        fit_rms_px: RMS pixel residual of the fit over every pose, for estimators that fit
            pixels (the bundle adjustment); else NaN.
    """

    H: np.ndarray
    points: np.ndarray
    goal_points: np.ndarray
    cameras: tuple[np.ndarray, np.ndarray]
    plane_at_infinity: np.ndarray | None = None
    warnings: tuple[str, ...] = ()
    uncertainty: Callable[[np.ndarray, int], PlanUncertainty] | None = None
    fit_rms_px: float = float("nan")


Estimator = Callable[[Reconstruction], MotionEstimate]


def fixed_plane_of_motions(motions: Sequence[np.ndarray]) -> np.ndarray | None:
    """The plane pi with H_j^T pi = pi for every det-normalised motion: `(4,)` unit.

    Every rigid motion of the gripper fixes the plane at infinity, so several motions pin it
    down by linear least squares (Zisserman, Beardsley & Reid 1995). Estimates with
    det H <= 0 are not displacements and are left out; None when none is left.
    """
    admissible = [H for H in motions if np.linalg.det(H) > 0]
    if not admissible:
        return None
    system = np.vstack([normalize_motion(H).T - np.eye(4) for H in admissible])
    _, _, vt = np.linalg.svd(system)
    return vt[-1]


def plane_from_extra_poses(H: np.ndarray, poses: np.ndarray) -> np.ndarray | None:
    """pi_inf from the extra poses' DLT motions, only where the motion H alone does not fix it.

    A pure rotation leaves a pencil of fixed planes, so the other motions must single pi_inf
    out (their common fixed plane). Otherwise H's own screw gives it (eqs. 4-5): under noise
    the least-squares fixed plane of several noisy DLTs is measured far worse (benchmarks/
    README.md, "planner.py"). `poses` `(J, M, 4)`; None when H fixes the plane or J = 2.
    """
    if len(poses) <= 2:
        return None
    try:
        if analyse_screw(H).plane_at_infinity is not None:
            return None
    except DrakeIbvsError:
        pass  # no admissible eigen-structure: let the other motions decide
    return fixed_plane_of_motions([H] + [estimate_motion_linear(poses[0], X) for X in poses[2:]])


def estimate_linear(recon: Reconstruction) -> MotionEstimate:
    """The normalised DLT (eq. 1); see :func:`plane_from_extra_poses` for extra poses."""
    poses = recon.poses
    H = estimate_motion_linear(poses[0], poses[1])
    return MotionEstimate(H, poses[0], poses[1], recon.cameras, plane_from_extra_poses(H, poses))
