"""Configurations whose plan the pixels do not determine, measured in units of the noise.

Each test is projective (it holds in any projective frame) and compares a pixel residual
with the image noise the planner sees, F's epipolar RMS, so that it means the same at any
image size and noise level.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.reconstruction import Reconstruction

#: The noise level never counts as below this (px): exact images have no noise to compare
#: with, and then only a residual below it is "no residual".
NOISE_FLOOR_PX = 1e-3


def noise_level_px(recon: Reconstruction) -> float:
    """The noise of one pixel coordinate: F's epipolar RMS / sqrt 2, corrected for the 7
    degrees of freedom F took from its N correspondences (floored at :data:`NOISE_FLOOR_PX`).
    The epipolar distance has the errors of both images in it."""
    count = recon.scene_correspondences.shape[1] + recon.images.shape[0] * recon.images.shape[2]
    dof = np.sqrt(count / max(count - 7, 1))
    return max(dof * recon.epipolar_rms_px / np.sqrt(2.0), NOISE_FLOOR_PX)


@dataclass(frozen=True)
class Coplanarity:
    """How far the gripper is from planar, pooled over all its poses.

    Attributes:
        residual_px: RMS right-image distance (degrees-of-freedom corrected) of the gripper
            points from the best plane of each pose, each point slid along its left ray.
        noise_px: the noise level it is compared with (:func:`noise_level_px`).
    """

    residual_px: float
    noise_px: float

    @property
    def ratio(self) -> float:
        """residual / noise: about 1 for a planar gripper, large for a solid one."""
        return self.residual_px / self.noise_px


def _plane_residuals(P: np.ndarray, P2: np.ndarray, X: np.ndarray) -> np.ndarray:
    """`(M,)` distances (px, both images) of `(M, 4)` points from their best plane.

    Each point X_i slides along its ray of the first camera, X_i + s_i C (its left pixel
    does not move), onto the plane pi (pi^T C = -1, so s_i = pi^T X_i); its right pixel moves
    by ~ s_i g_i along the epipolar line, g_i its derivative along the ray. Split between
    the two images, that is |s_i g_i| / sqrt(1 + k_i^2), k_i the plane homography's
    magnification along the epipolar line (right px per left px): a plane seen obliquely by
    the left camera turns a small left error into a large right one. The plane minimising
    the sum of squares is a weighted linear least-squares fit, refitted as k changes.
    """
    _, _, vt = np.linalg.svd(P)
    centre = vt[-1]  # (4,) P C = 0
    x2 = X @ P2.T  # (M, 3)
    epipole2 = P2 @ centre  # (3,) right epipole
    gradient = (epipole2[:2][None] * x2[:, 2:] - x2[:, :2] * epipole2[2]) / x2[:, 2:] ** 2
    speed = np.linalg.norm(gradient, axis=1)  # (M,) right px per unit s
    x = X @ P.T
    pixels = x[:, :2] / x[:, 2:]
    _, _, vt2 = np.linalg.svd(P2)
    epipole = P @ vt2[-1]  # (3,) left epipole
    along = pixels * epipole[2] - epipole[:2]  # (M, 2) the left epipolar lines' directions
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-300)
    base = -centre / (centre @ centre)  # pi_0 with pi_0^T C = -1
    null = np.linalg.svd(centre[None])[2][1:].T  # (4, 3), C^T null = 0
    back = np.linalg.pinv(P)  # (4, 3)
    magnification = np.ones(len(X))
    for _ in range(3):
        weight = speed / np.sqrt(1.0 + magnification**2)
        y = np.linalg.lstsq(weight[:, None] * (X @ null), -weight * (X @ base), rcond=None)[0]
        plane = base + null @ y
        # plane homography H = P2 (I - C pi^T / pi^T C) P^+ and its derivative along the line
        H = P2 @ (np.eye(4) + np.outer(centre, plane)) @ back
        h = np.column_stack([pixels, np.ones(len(X))]) @ H.T
        jacobian = (H[None, :2, :2] - h[:, :2, None] * H[None, 2:, :2] / h[:, 2:, None]) / h[
            :, 2:, None
        ]
        magnification = np.linalg.norm(np.einsum("mij,mj->mi", jacobian, along), axis=1)
    return weight * (X @ plane)


def gripper_coplanarity(recon: Reconstruction) -> Coplanarity:
    """The gripper's distance from planar (:class:`Coplanarity`) over every pose.

    Coplanarity is a projective invariant, so the projective reconstruction decides it; a
    plane has 3 degrees of freedom per pose, which the RMS is corrected for.
    """
    P, P2 = recon.cameras
    residuals = np.concatenate([_plane_residuals(P, P2, X) for X in recon.poses])
    num_poses, num_points = recon.poses.shape[:2]
    dof = max(num_poses * (num_points - 3), 1)
    return Coplanarity(float(np.sqrt(np.sum(residuals**2) / dof)), noise_level_px(recon))


#: Two poses of a gripper closer to planar than this (:attr:`Coplanarity.ratio`) are refused,
#: and closer than NEAR_PLANAR_RATIO get a warning. A planar gripper at +-1 px measures a
#: median ratio of 1.0 (p95 2.2), the synthetic 5-point grippers (no four within 10 % of
#: coplanar) a median of 4.6 (p5 2.5) at +-1 px but only 1.75 at +-3 px, where five points
#: cannot tell them from planar: refusing below 1.3 refused 27 % of those healthy tasks, so
#: the refusal needs a residual below the noise (benchmarks/README.md, "degeneracy.py").
PLANAR_RATIO = 1.0
NEAR_PLANAR_RATIO = 2.0
#: A planar gripper with fewer extra poses than this gets a warning: each pose of a plane
#: adds two constraints on the upgrade, as in planar camera calibration (Zhang 2000); on the
#: real chessboard (six corners) 4 and 6 extra poses still left turns 16-34 deg off, 8 at
#: most 3.8 deg (benchmarks/README.md, "degeneracy.py").
PLANAR_MIN_EXTRA_POSES = 8


def check_gripper_planarity(recon: Reconstruction) -> list[str]:
    """Refuse a planar gripper seen in two poses; warnings for the nearly planar ones."""
    coplanarity = gripper_coplanarity(recon)
    num_extra = recon.poses.shape[0] - 2
    found = (
        f"the gripper points are {'nearly ' if coplanarity.ratio >= PLANAR_RATIO else ''}"
        f"coplanar: the best plane through them leaves an RMS of {coplanarity.residual_px:.2f} "
        f"px, {coplanarity.ratio:.1f} times the image noise ({coplanarity.noise_px:.2f} px, "
        "from F)"
    )
    why = (
        "two poses of a planar gripper do not fix the 4x4 projective motion (its plane at "
        "infinity), so the plan would be the camera priors' guess"
    )
    if num_extra == 0 and coplanarity.ratio < PLANAR_RATIO:
        raise DrakeIbvsError(
            f"{found}; {why}; use gripper points well off that plane, or give extra_poses "
            f"(at least {PLANAR_MIN_EXTRA_POSES} other poses of the gripper)"
        )
    if num_extra == 0 and coplanarity.ratio < NEAR_PLANAR_RATIO:
        return [
            f"{found}; {why}, and a nearly planar one fixes it only weakly: the plan may be "
            "far off; use gripper points farther off that plane, or give extra_poses"
        ]
    if 0 < num_extra < PLANAR_MIN_EXTRA_POSES and coplanarity.ratio < PLANAR_RATIO:
        return [
            f"{found}, and only {num_extra} extra pose(s) fix its plane at infinity: the plan "
            f"may be far off; give at least {PLANAR_MIN_EXTRA_POSES} extra_poses"
        ]
    return []


def pose_coplanarity_ratios(recon: Reconstruction) -> np.ndarray:
    """`(J,)` each pose's :attr:`Coplanarity.ratio`: its gripper points' distance from their
    best plane (degrees-of-freedom corrected) over the image noise."""
    P, P2 = recon.cameras
    dof = max(recon.poses.shape[1] - 3, 1)
    residuals = np.array([_plane_residuals(P, P2, X) for X in recon.poses])  # (J, M)
    return np.sqrt(np.sum(residuals**2, axis=1) / dof) / noise_level_px(recon)


def check_planar_in_one_pose(recon: Reconstruction) -> list[str]:
    """A warning for two poses of a gripper that is (nearly) planar in one and solid in the
    other, which a rigid gripper cannot be.

    Coplanarity is invariant under the gripper's rigid motion as well as projectively, so a
    gripper flat at one pose is flat at all; a solid-looking other pose is then the camera
    model's error, not the gripper's shape, and the two poses do not fix the motion. The
    pooled test (:func:`check_gripper_planarity`) misses it, as the solid pose carries the
    RMS. This happens with a lens the model fits worse in one part of the image: on the
    stereo chessboard with the division model removed, one pose of the board measures 3.8
    times the noise and the others 0.3-2.1 (benchmarks/README.md, "distortion.py").
    """
    if recon.poses.shape[0] != 2 or gripper_coplanarity(recon).ratio < NEAR_PLANAR_RATIO:
        return []  # (a pooled ratio that low has its own warning or error)
    ratios = pose_coplanarity_ratios(recon)
    flat, solid = int(np.argmin(ratios)), int(np.argmax(ratios))
    if not (ratios[flat] < NEAR_PLANAR_RATIO <= ratios[solid]):
        return []
    names = ("initial", "goal")
    return [
        f"the gripper points are {'' if ratios[flat] < PLANAR_RATIO else 'nearly '}coplanar at "
        f"the {names[flat]} pose ({ratios[flat]:.1f} times the image noise from their best "
        f"plane) but not at the {names[solid]} pose ({ratios[solid]:.1f} times): a rigid "
        "gripper is planar at every pose or at none, so the camera model misfits one view, "
        "and two poses of a planar gripper do not fix the motion: the plan may be far off; "
        "give extra_poses or gripper points well off that plane"
    ]


#: The goal is "the initial pose" when the gripper's pixels move by less than this multiple of
#: the noise of a pixel difference (RMS over every point of both images).
NO_MOTION_RATIO = 3.0


def check_significant_motion(recon: Reconstruction) -> None:
    """Refuse a goal that equals the initial view within the image noise."""
    displacement = recon.images[1] - recon.images[0]  # (2, M, 2)
    rms = float(np.sqrt(np.mean(np.sum(displacement**2, axis=-1))))
    noise = np.sqrt(2.0) * noise_level_px(recon)  # per coordinate of a difference
    if rms < NO_MOTION_RATIO * noise * np.sqrt(2.0):
        raise DrakeIbvsError(
            f"no significant motion: the goal's pixels differ from the initial ones by an RMS "
            f"of {rms:.2f} px, within {NO_MOTION_RATIO:.0f} times the image noise "
            f"({noise_level_px(recon):.2f} px per coordinate, from F); the motion, and so the "
            "plan, is not determined by noise alone: the gripper is already at the goal"
        )


#: Correspondences within this multiple of the noise of a transfer (twice a coordinate's:
#: both images' errors add up), and of F_PLANE_FLOOR_PX, of one homography count as on its
#: plane (F fitted to one plane overfits its noise, hence the floor). F is refused when
#: fewer than F_PLANE_MIN_OFF are off it (a plane and two points off it fix F only when
#: exact), and a warning says so below F_PLANE_WARN_OFF.
F_PLANE_RATIO = 4.0
F_PLANE_FLOOR_PX = 2.0
F_PLANE_MIN_OFF = 2
F_PLANE_WARN_OFF = 6


def check_fundamental_not_planar(recon: Reconstruction) -> list[str]:
    """Refuse F from correspondences that (nearly) all lie on one scene plane."""
    left = np.vstack([recon.scene_correspondences[0], recon.images[:, 0].reshape(-1, 2)])
    right = np.vstack([recon.scene_correspondences[1], recon.images[:, 1].reshape(-1, 2)])
    threshold = max(F_PLANE_RATIO * 2.0 * noise_level_px(recon), F_PLANE_FLOOR_PX)
    homography, mask = cv2.findHomography(left, right, cv2.RANSAC, threshold, maxIters=200)
    if homography is None or mask is None:
        return []
    off = int(len(left) - mask.sum())
    found = (
        f"{len(left) - off} of the {len(left)} correspondences of F lie within "
        f"{threshold:.2f} px of one plane-induced homography, {off} off it"
    )
    if off < F_PLANE_MIN_OFF:
        raise DrakeIbvsError(
            f"the fundamental matrix is not determined: {found}; points on one scene plane "
            "fix only that plane's homography, not the epipolar geometry; add calibration "
            "correspondences well off that plane (at other depths)"
        )
    if off < F_PLANE_WARN_OFF:
        return [
            f"the fundamental matrix rests on few points: {found}; F, and so the plan, is "
            "poorly determined; add calibration correspondences off that plane"
        ]
    return []


def check_epipoles_outside_gripper(recon: Reconstruction) -> list[str]:
    """A warning when an epipole lies inside the gripper's image at the initial or goal pose.

    Near the epipole the two rays of a point are nearly parallel (both run along the
    baseline), so its depth, and the motion, are poorly determined.
    """
    _, _, vt = np.linalg.svd(recon.F)
    _, _, vt_t = np.linalg.svd(recon.F.T)
    warnings = []
    for side, epipole in (("left", vt[-1]), ("right", vt_t[-1])):
        if abs(epipole[2]) < 1e-12:
            continue
        point = epipole[:2] / epipole[2]
        for pose, name in ((0, "initial"), (1, "goal")):
            hull = cv2.convexHull(recon.images[pose, 0 if side == "left" else 1].astype(np.float32))
            if cv2.pointPolygonTest(hull, (float(point[0]), float(point[1])), False) >= 0:
                warnings.append(
                    f"the {side} epipole ({point[0]:.0f}, {point[1]:.0f}) px lies inside the "
                    f"gripper's {side} image at the {name} pose: there the two cameras' rays "
                    "run nearly parallel along the baseline, so the depths, and the plan, are "
                    "poorly determined; move a camera sideways (the baseline across the view)"
                )
                break
    return warnings


def input_degeneracy_warnings(recon: Reconstruction) -> list[str]:
    """Every check of the reconstruction before a motion is estimated: warnings, or a
    DrakeIbvsError for a configuration whose plan the pixels do not determine."""
    warnings = check_fundamental_not_planar(recon)
    check_significant_motion(recon)
    epipoles = check_epipoles_outside_gripper(recon)
    try:
        warnings += check_gripper_planarity(recon)
    except DrakeIbvsError as error:
        if not epipoles:
            raise
        # near an epipole the disparities, and so the parallax off a plane, vanish
        raise DrakeIbvsError(f"{error}; and {epipoles[0]}") from None
    return warnings + epipoles


#: Near a half turn the images barely fix which way round the gripper turns (at 180 deg both
#: ways reach the goal, and the sign of H that tells the screw's axis from its line at
#: infinity is lost, tr H = 2 + 2 cos theta = 0): estimated turns above HALF_TURN_WARN_DEG get
#: a warning and above HALF_TURN_REFUSE_DEG are refused, unless the images are exact, the
#: screw general and the fit exact (then so is the estimate; at exactly 180 deg the fit of
#: exact images is not, and where it ends depends on the machine's rounding). At +-1 px,
#: the turns of 175-180 deg planned more than 10 px off were estimated at 164-179 deg
#: (benchmarks/README.md).
HALF_TURN_WARN_DEG = 160.0
HALF_TURN_REFUSE_DEG = 177.0
#: The sense of the turn is fixed by the images only where the angle's interval stays clear
#: of a half turn: a turn of 180 - d deg and one of 180 + d deg the other way round reach the
#: same goal. A plan whose theta + HALF_TURN_SENSE_Z sd reaches 180 deg (sd: the fit's
#: standard deviation of theta; 2.576, the two-sided 99 % point) gets the half-turn warning
#: at any estimated angle: at +-1 px, exact half turns were estimated as low as 160 deg.
HALF_TURN_SENSE_Z = 2.576


def check_half_turn(
    theta: float,
    kind: str,
    epipolar_rms_px: float,
    theta_sd: float = float("nan"),
    fit_rms_px: float = float("nan"),
) -> list[str]:
    """Refuse or warn about an estimated rotation `theta` (rad) near a half turn.

    `theta_sd` (rad) is the fit's standard deviation of theta, NaN when the method has none;
    `epipolar_rms_px` tells exact images (no noise) from noisy ones, and `fit_rms_px` (NaN
    for a method without a fit) whether the motion's fit to exact images is exact too.
    """
    degrees = float(np.rad2deg(theta))
    noisy = epipolar_rms_px > NOISE_FLOOR_PX
    inexact = noisy or kind == "pure_rotation" or fit_rms_px > NOISE_FLOOR_PX
    if degrees >= HALF_TURN_REFUSE_DEG and inexact:
        raise DrakeIbvsError(
            f"the gripper turns by {degrees:.1f} deg, within {180 - HALF_TURN_REFUSE_DEG:.0f} "
            "deg of a half turn: the images do not fix which way round it turns (both reach "
            "the goal), nor tell the screw's axis from its line at infinity, so the views are "
            "not determined; plan via an intermediate goal (two turns of about half as much)"
        )
    reach = degrees + HALF_TURN_SENSE_Z * float(np.rad2deg(theta_sd))
    if noisy and (degrees >= HALF_TURN_WARN_DEG or reach >= 180.0):
        spread = f" +- {np.rad2deg(theta_sd):.1f} (1 sd)" if np.isfinite(theta_sd) else ""
        return [
            f"the gripper turns by {degrees:.1f}{spread} deg, near a half turn: the images "
            "barely fix which way round it turns, so the views may turn the other way or be "
            "far off; plan via an intermediate goal (two smaller turns)"
        ]
    return []
