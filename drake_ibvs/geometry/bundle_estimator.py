"""The `bundle` estimator: metric bundle adjustment from searched planes at infinity."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.bundle_adjustment import (
    EuclideanModel,
    ImageFramePrior,
    first_motion_angle,
    is_admissible,
    model_parameters,
    most_plausible,
    refit_without_priors,
    screen_candidates,
)
from drake_ibvs.geometry.degeneracy import NEAR_PLANAR_RATIO, pose_coplanarity_ratios
from drake_ibvs.geometry.estimate import MotionEstimate, estimate_linear, fixed_plane_of_motions
from drake_ibvs.geometry.motion import estimate_motion_linear
from drake_ibvs.geometry.plane_search import candidate_planes
from drake_ibvs.geometry.reconstruction import Reconstruction
from drake_ibvs.geometry.screw import analyse_screw
from drake_ibvs.geometry.uncertainty import BundleCovariance

#: The search for the plane at infinity (:func:`plane_search.candidate_planes
#: <drake_ibvs.geometry.plane_search.candidate_planes>`): a few planes polished by their
#: pixel score, then further grid planes, best score first. Two poses leave near-ties at
#: the paper's noise level, which need many diverse starts (eight shells of grid planes;
#: four or twelve fail more often); extra poses pin the plane down, and fewer do. The
#: polished planes only seed the bundle adjustment, so 20 steps do (40 gain nothing).
SEARCH = {
    "two_poses": {
        "num_candidates": 3,
        "num_polished": 8,
        "iterations": 20,
        "num_unpolished": 80,
        "radii": (0.1, 0.2, 0.3, 0.45, 0.6, 0.7, 0.8, 0.9),
    },
    "extra_poses": {"num_candidates": 1, "num_polished": 2, "iterations": 5, "num_unpolished": 10},
}
#: Every start is adjusted briefly (iterations); (how many of the best, iterations) are then
#: adjusted further (:func:`~drake_ibvs.geometry.bundle_adjustment.screen_candidates`). Two poses
#: leave slow, nearly flat valleys, so their screening runs longer; with the image-frame
#: prior (:data:`FRAME_PRIOR`) holding the valleys, 20 screening steps and 4 polished fits
#: fail no more often than 30 and 6 and save ~10 ms.
SCREEN_ITERATIONS = {"two_poses": 20, "extra_poses": 10}
POLISH = {"two_poses": (4, 100), "extra_poses": (2, 70)}
#: Fits within this factor of the best RMS count as equally good; among them the one with
#: the squarest pixels wins (:func:`~drake_ibvs.geometry.bundle_adjustment.most_plausible`).
SIMILAR_FIT = 1.2
#: A fit whose cost exceeds this multiple of the best one's (RMS ratio 1.41 > SIMILAR_FIT)
#: cannot be chosen, so its polish stops.
PRUNE_RATIO = 2.0
#: A fit is poor, and the result carries a warning, when its RMS exceeds this multiple of
#: F's epipolar RMS (plus a floor, px): for a good fit both measure the same image noise.
POOR_FIT_RATIO = 3.0
POOR_FIT_FLOOR_PX = 1e-6
#: The square-pixel prior inside the adjustment (:mod:`~.bundle_adjustment`): its
#: residuals (relative skew and aspect error of both cameras) are weighted by this
#: factor times F's epipolar RMS, i.e. a prior standard deviation of ~1/40 = 2.5 % in units
#: of the image noise (0 for noise-free images). Two poses leave near-ties that the pixels
#: cannot break, and the prior does; extra poses pin the upgrade down and need none (a prior
#: there fails more often at a = 3).
INTRINSICS_PRIOR = {"two_poses": 40.0, "extra_poses": 0.0}
#: The weak principal-point and focal-length prior inside the adjustment
#: (:class:`~.bundle_adjustment.ImageFramePrior`, its centre and size taken from the
#: pixels seen, :func:`_image_frame_prior`): (principal-point, log focal length) weights in
#: units of F's epipolar RMS, i.e. prior standard deviations of 1/5 of the extent of the
#: points seen and a factor e in focal length; None for none. Two poses leave valleys along
#: which the principal point wanders off the image and the focal length drifts down to a
#: few pixels, with the pixel RMS nearly constant; square pixels alone do not hold them
#: (the principal-point term does most of the work). Extra poses fix the cameras.
FRAME_PRIOR: dict[str, tuple[float, float] | None] = {"two_poses": (5.0, 1.0), "extra_poses": None}


#: The angle is fixed by the pixels alone when the priors shrink its standard deviation by
#: less than this factor (then the pixel-only fit is planned from, :func:`_unbiased`).
PRIOR_INFORMATION_RATIO = 1.1
#: Levenberg-Marquardt steps of the pixel-only refit.
FREE_ITERATIONS = 200
#: The priors contradict the pixels when refining their fit on the pixels alone lowers the
#: pixel cost by more than this many noise variances (:func:`prior_conflict`): cameras that
#: are not square-pixel cameras aimed at the points (a real rig's K may have a skew, an
#: aspect far from 1 and its principal point off the image) cannot be bent onto the priors'
#: model without bending the motion. Priors that hold cost the pixels about one variance per
#: direction they fix (ten terms); the noise variance is the refit's own, so the test does
#: not depend on the image noise or on the number of points, where a ratio of the RMS
#: would (with 40 points, an RMS 1.4 times that of the refit is a cost ~150 variances
#: higher). The fit is then redone with the priors' weights times
#: :data:`CONFLICT_PRIOR_SCALE`: weak enough that the pixels decide, still strong enough to
#: choose along the directions the pixels leave free.
PRIOR_CONFLICT_CHI2 = 20.0
#: With few points the refit's own variance is a coarse unit (eleven degrees of freedom for
#: five points in two poses), so an RMS above this multiple of the refit's also counts as a
#: conflict: the stricter of the two rules decides, and from six points on it is the test in
#: variances (at six points the two agree).
PRIOR_CONFLICT_RATIO = 1.5
CONFLICT_PRIOR_SCALE = 0.1
#: The priors also conflict with the pixels when they move the angle by more than this many
#: standard deviations of the move (:func:`angle_shift_z`), the floor of which is this
#: fraction of the pixel-only angle's standard deviation.
ANGLE_SHIFT_Z = 3.0
ANGLE_SHIFT_FLOOR = 0.1
#: The refit that serves the conflict test alone ends once the test is decided
#: (:class:`_ConflictDecided`): the change over this many steps, projected at this multiple
#: over the steps left.
REFIT_WINDOW = 10
REFIT_PROJECTION = 3.0


def _image_frame_prior(recon: Reconstruction, weights: tuple[float, float]) -> ImageFramePrior:
    """The :class:`~drake_ibvs.geometry.bundle_adjustment.ImageFramePrior` of the pixels seen.

    The planner is not told the image size; the gripper points at every pose and the
    calibration points (reprojected: the consistent ones) stand in for it. Each camera's
    expected principal point is the middle of its points' bounding box, and the expected
    focal length their larger extent (the mean over both cameras). `weights` (centre, log
    focal length) are in units of F's epipolar RMS, so the prior vanishes on exact images.
    """
    projected = np.einsum("cij,nj->cni", np.stack(recon.cameras), recon.scene_points)
    seen = np.concatenate(
        [
            np.swapaxes(recon.images, 0, 1).reshape(2, -1, 2),
            projected[..., :2] / projected[..., 2:],
        ],
        axis=1,
    )  # (2, K, 2)
    low, high = seen.min(axis=1), seen.max(axis=1)
    size = float(np.mean(np.max(high - low, axis=1)))
    scale = recon.epipolar_rms_px
    return ImageFramePrior(0.5 * (low + high), size, weights[0] * scale, weights[1] * scale)


def _candidate_planes(recon: Reconstruction) -> list[np.ndarray]:
    """Starting planes at infinity `(4,)` (working frame) for the bundle adjustment."""
    poses = recon.poses
    motions = [estimate_motion_linear(poses[0], X) for X in poses[1:]]
    seeds = []
    if len(motions) > 1 and (fixed := fixed_plane_of_motions(motions)) is not None:
        seeds.append(fixed)
    try:
        screw = analyse_screw(motions[0])
    except DrakeIbvsError:  # a noisy DLT often has no admissible eigen-structure
        screw = None
    if screw is not None:
        if screw.plane_at_infinity is None and len(motions) == 1:
            return []  # an exact pure rotation: one motion does not fix the plane
        if screw.plane_at_infinity is not None:
            seeds.append(screw.plane_at_infinity)
    options = SEARCH["two_poses" if len(motions) == 1 else "extra_poses"]
    planes = candidate_planes(
        poses, recon.images, recon.cameras, seeds, scene_points=recon.scene_points, **options
    )
    if screw is not None and screw.kind == "pure_translation":
        # Every plane through the translation's point at infinity is fixed by a pure
        # translation, so the search cannot single pi_inf out; the DLT's own plane can.
        planes.insert(0, screw.plane_at_infinity)
    return planes


def _covariance(
    recon: Reconstruction,
    canonical: tuple[np.ndarray, np.ndarray],
    parameters: np.ndarray,
    prior_weight: float,
    frame_prior: ImageFramePrior | None,
    scene_points: np.ndarray,
) -> BundleCovariance:
    """The :class:`BundleCovariance` of a fit `(N,)` of the canonical frame's problem."""
    return BundleCovariance(
        recon.images, canonical[1], parameters, prior_weight, frame_prior, scene_points,
        recon.scene_correspondences,
    )  # fmt: skip


def _pixels_fix_the_angle(covariance: BundleCovariance) -> bool:
    """True if the priors of a fit barely narrow its angle (:data:`PRIOR_INFORMATION_RATIO`).

    The priors are there to fix what the pixels leave free. Where the pixels fix the angle
    by themselves, the priors cannot make its standard deviation much smaller and can only
    pull the fit off the maximum-likelihood one; on a critical motion (every motion and the
    rig's relative pose turns about parallel axes, as on a turntable) the metric upgrade is
    ambiguous, and the pull is a bias of the angle of up to a few standard deviations.
    """
    return bool(
        covariance.without_priors().angle_sd <= PRIOR_INFORMATION_RATIO * covariance.angle_sd
    )


def _unbiased(
    model: EuclideanModel,
    recon: Reconstruction,
    canonical: tuple[np.ndarray, np.ndarray],
    scene_points: np.ndarray,
    covariance: BundleCovariance,
    free: tuple[EuclideanModel, np.ndarray] | None = None,
) -> tuple[EuclideanModel, BundleCovariance]:
    """The fit to plan from, and its covariance: the priors' fit `model` (`covariance`), or
    where the pixels fix the angle (:func:`_pixels_fix_the_angle`), the same fit on the
    pixels alone (`free`, the model and its parameters, when already refitted in full),
    when it still leaves every point on one side of its plane at infinity."""
    if not _pixels_fix_the_angle(covariance):
        return model, covariance
    if free is None:
        free = refit_without_priors(model, recon.images, canonical, FREE_ITERATIONS)
    free, parameters = free
    if not is_admissible(free, canonical, scene_points):
        return model, covariance
    return free, _covariance(recon, canonical, parameters, 0.0, None, scene_points)


@dataclass(frozen=True)
class _Adjusted:
    """The fits of one adjustment: all of them, the most plausible (None if none), and the
    priors they were fitted with."""

    finals: list[EuclideanModel]
    model: EuclideanModel | None
    prior_weight: float
    frame_prior: ImageFramePrior | None


def _fit_covariance(
    recon: Reconstruction,
    canonical: tuple[np.ndarray, np.ndarray],
    fit: _Adjusted,
    scene_points: np.ndarray,
) -> BundleCovariance:
    """The :class:`BundleCovariance` of the most plausible fit of `fit`, with its priors."""
    parameters, priors = model_parameters(fit.model), (fit.prior_weight, fit.frame_prior)
    return _covariance(recon, canonical, parameters, *priors, scene_points)


def _adjust(
    recon: Reconstruction,
    planes: list[np.ndarray],
    scene_points: np.ndarray,
    prior_scale: float,
    seeds: int = 0,
) -> _Adjusted:
    """The adjusted fits from `planes` (canonical frame; the first `seeds` of them given, not
    searched), with the priors' weights times `prior_scale`."""
    G = recon.frame
    poses = recon.poses @ G
    canonical = (recon.cameras[0] @ G, recon.cameras[1] @ G)
    case = "two_poses" if len(poses) == 2 else "extra_poses"
    keep, iterations = POLISH[case]
    keep += seeds  # a seed never takes a searched start's place in the polish
    weights = FRAME_PRIOR[case]
    frame_prior = (
        None
        if weights is None
        else _image_frame_prior(recon, (prior_scale * weights[0], prior_scale * weights[1]))
    )
    prior_weight = prior_scale * INTRINSICS_PRIOR[case] * recon.epipolar_rms_px
    finals = screen_candidates(
        poses,
        recon.images,
        canonical,
        planes,
        keep,
        SCREEN_ITERATIONS[case],
        iterations,
        PRUNE_RATIO,
        scene_points,
        prior_weight,
        frame_prior,
    )
    model = most_plausible(finals, canonical, SIMILAR_FIT, scene_points) if finals else None
    return _Adjusted(finals, model, prior_weight, frame_prior)


def conflict_rms(model: EuclideanModel) -> float:
    """The pixel RMS (px) below which refining the priors' fit `model` on the pixels alone
    shows that the priors contradict the pixels: a cost drop above
    :data:`PRIOR_CONFLICT_CHI2` times the noise variance that the refit leaves (its residual
    sum over its degrees of freedom), or `model`'s RMS above :data:`PRIOR_CONFLICT_RATIO`
    times the refit's (with the noise floor)."""
    by_ratio = (model.rms_px - POOR_FIT_FLOOR_PX) / PRIOR_CONFLICT_RATIO
    residuals = 4 * len(model.rotations) * len(model.points)  # two cameras, two coordinates
    freedom = residuals - model_parameters(model).size
    if freedom <= 0:
        return by_ratio
    # (rms^2 - refit^2) freedom > chi2 refit^2 + floor, solved for the refit's RMS
    square = (model.rms_px**2 * freedom - POOR_FIT_FLOOR_PX) / (freedom + PRIOR_CONFLICT_CHI2)
    return max(by_ratio, float(np.sqrt(max(square, 0.0))))


def angle_identified(recon: Reconstruction) -> bool:
    """False for two poses of a gripper that is (nearly) planar at either: the pixels alone
    do not fix the motion's upgrade then, so the pixel-only angle is no estimate to test
    the priors' one against (:func:`angle_shift_z`); its covariance is the linearisation's
    guess at a direction the pixels leave free."""
    if recon.poses.shape[0] != 2:
        return True
    return bool(np.min(pose_coplanarity_ratios(recon)) >= NEAR_PLANAR_RATIO)


def prior_conflict(
    model: EuclideanModel, free: EuclideanModel, covariance: BundleCovariance | None = None
) -> bool:
    """True if the priors' fit `model` explains the pixels much worse than `free`, the same
    fit refined on the pixels alone (:func:`conflict_rms`), or, given `model`'s
    `covariance` (None where the angle is not identified, :func:`angle_identified`), if the
    priors move its angle away from `free`'s (:func:`angle_shift_z`)."""
    if free.rms_px < conflict_rms(model):
        return True
    return covariance is not None and angle_shift_z(model, free, covariance) > ANGLE_SHIFT_Z


def _angle(model: EuclideanModel) -> float:
    """The rotation angle (rad) of `model`'s first motion."""
    return float(np.linalg.norm(cv2.Rodrigues(model.rotations[1])[0]))


def angle_shift_z(
    model: EuclideanModel, free: EuclideanModel, covariance: BundleCovariance
) -> float:
    """How far the priors moved the angle: |theta - theta_free| over its standard deviation.

    A Hausman test on the angle: where the priors hold, both fits estimate the same angle,
    the priors' one more precisely, and their difference has the variance of the
    pixel-only angle less that of the priors' one (both from `covariance`, at `model`). A
    critical motion leaves a direction along which the priors can move the angle at
    almost no pixel cost, so that the cost test cannot see them bend it; this test can.
    The variance has a floor of (:data:`ANGLE_SHIFT_FLOOR` x the pixel-only sd)^2, for
    priors that barely inform the angle.
    """
    spread = angle_shift_spread(covariance)
    if not np.isfinite(spread) or spread <= 0:
        return 0.0
    return float(abs(_angle(model) - _angle(free)) / spread)


def angle_shift_spread(covariance: BundleCovariance) -> float:
    """The standard deviation (rad) of the pixel-only angle less the priors' one, where the
    priors hold (:func:`angle_shift_z`), from a priors' fit's `covariance`."""
    pixel_sd, prior_sd = covariance.without_priors().angle_sd, covariance.angle_sd
    return float(np.sqrt(max(pixel_sd**2 - prior_sd**2, (ANGLE_SHIFT_FLOOR * pixel_sd) ** 2)))


class _ConflictDecided:
    """The stopping rule of a pixel-only refit that serves the conflict test alone.

    The test (:func:`prior_conflict`) fires when the refit's pixel cost falls below its
    threshold or its angle moves too far from the priors' fit's. The cost only falls, so
    once below the threshold it stays; a refit whose angle has moved too far is taken to
    stay there too. The refit may also end once neither can happen: the cost would stay
    above the threshold, and the angle within its limit, even if each went on changing
    :data:`REFIT_PROJECTION` times as fast as over the last :data:`REFIT_WINDOW` steps for
    every step left. (Two poses leave the pixel-only cost slow valleys, where the refit
    would otherwise take every one of its steps.) Without a `covariance` the angle is not
    tested (:func:`angle_identified`).
    """

    def __init__(
        self,
        model: EuclideanModel,
        covariance: BundleCovariance | None,
        pixels: int,
        iterations: int,
    ):
        self.threshold = conflict_rms(model) ** 2 * pixels / 2  # the RMS as a cost
        self.angle = _angle(model)
        self.angle_limit = (
            np.inf if covariance is None else ANGLE_SHIFT_Z * angle_shift_spread(covariance)
        )
        self.iterations = iterations
        self.costs: list[float] = []
        self.shifts: list[float] = []

    def __call__(self, iteration: int, x: np.ndarray, cost: np.ndarray) -> np.ndarray:
        self.costs.append(float(cost[0]))
        self.shifts.append(abs(float(first_motion_angle(x[0])) - self.angle))
        if self.costs[-1] < self.threshold or self.shifts[-1] > self.angle_limit:
            return np.ones(1, dtype=bool)
        if len(self.costs) <= REFIT_WINDOW:
            return np.zeros(1, dtype=bool)
        left = REFIT_PROJECTION * (self.iterations - iteration) / REFIT_WINDOW
        cost_reach = left * (self.costs[-1 - REFIT_WINDOW] - self.costs[-1])
        shift_reach = left * abs(self.shifts[-1] - self.shifts[-1 - REFIT_WINDOW])
        decided = (
            self.costs[-1] - cost_reach >= self.threshold
            and self.shifts[-1] + shift_reach <= self.angle_limit
        )
        return np.array([decided])


def estimate_bundle(
    recon: Reconstruction, seed_planes: Sequence[np.ndarray] = ()
) -> MotionEstimate:
    """Bundle adjustment over displacement conjugates H = A^-1 D A, jointly with the points.

    All residuals are in pixels, every pose (extra poses included) shares the one upgrade
    A, and the result is a displacement conjugate by construction
    (:mod:`drake_ibvs.geometry.bundle_adjustment`). The adjustment starts from many planes at
    infinity (a pixel-score search plus grid planes around the points); all are adjusted
    briefly, the best few to convergence, and the most plausible of the equally good fits
    is kept; a warning says so if even that fit is poor. Square pixels (zero skew, unit
    aspect) are a weak assumption: with two poses it enters the fit as a soft prior
    (:data:`INTRINSICS_PRIOR`, scaled to the image noise), and it chooses among fits that
    explain the pixels equally well (two poses of five points leave such ties at the
    paper's noise level); so does a weaker prior that the principal points lie near the
    middle of the points seen and the focal lengths are of the order of their extent
    (:data:`FRAME_PRIOR`); with extra poses the fit uses the pixels alone. Where the
    pixels refute the priors (their fit is much worse than the pixel-only refit, or its
    angle far from the refit's, :func:`prior_conflict`: a real camera's skew, aspect or
    principal point), the fit is redone with weaker priors (:data:`CONFLICT_PRIOR_SCALE`).
    A pure rotation without extra poses does not fix A's plane at infinity; the linear
    estimate is then returned for the screw fall-back. `seed_planes` `(4,)` (working
    frame) are further starting planes at infinity, adjusted with the searched ones, e.g.
    another plan's of the same views.
    """
    G = recon.frame  # canonical frame of F: X_c = G^T X
    canonical = (recon.cameras[0] @ G, recon.cameras[1] @ G)
    searched = _candidate_planes(recon)
    if not searched and not seed_planes:
        return estimate_linear(recon)
    planes = [G.T @ plane for plane in [*seed_planes, *searched]]
    scene_points = recon.scene_points @ G
    fit = _adjust(recon, planes, scene_points, 1.0, len(seed_planes))
    if fit.model is None:
        raise DrakeIbvsError(
            "no plane at infinity consistent with the gripper points was found: the "
            "stereo views are inconsistent with one rigid gripper; check the "
            "correspondences"
        )
    priors = fit.prior_weight > 0 or fit.frame_prior is not None
    covariance = _fit_covariance(recon, canonical, fit, scene_points)
    free = None
    if priors:
        # the refit is planned from only where the pixels fix the angle (_unbiased, which
        # then finds it run in full); else it only serves the conflict test, and ends once
        # that is decided
        in_full = _pixels_fix_the_angle(covariance)
        tested = covariance if angle_identified(recon) else None
        done = (
            None
            if in_full
            else _ConflictDecided(fit.model, tested, recon.images.size, FREE_ITERATIONS)
        )
        free = refit_without_priors(fit.model, recon.images, canonical, FREE_ITERATIONS, done)
        if prior_conflict(fit.model, free[0], tested):
            weak = _adjust(recon, planes, scene_points, CONFLICT_PRIOR_SCALE, len(seed_planes))
            if weak.model is not None:
                fit, free = weak, None
                covariance = _fit_covariance(recon, canonical, fit, scene_points)
    finals, model = fit.finals, fit.model
    warnings = ()
    limit = POOR_FIT_RATIO * recon.epipolar_rms_px + POOR_FIT_FLOOR_PX
    if model.rms_px > limit:
        warnings = (
            f"the bundle adjustment's RMS residual ({model.rms_px:.2f} px) is well above the "
            f"epipolar RMS of F ({recon.epipolar_rms_px:.2f} px): no rigid motion explains "
            "the views well, so the plan may be far off; check the correspondences or give "
            "extra_poses",
        )
    kept = model
    if priors:
        model, covariance = _unbiased(model, recon, canonical, scene_points, covariance, free)
    alternatives = [
        model_parameters(other)
        for other in finals
        if other is not kept and is_admissible(other, canonical, scene_points)
    ]
    covariance = covariance.with_alternatives(alternatives)
    return MotionEstimate(
        H=G @ model.motion(1) @ G.T,
        points=model.projective_points(0) @ G.T,
        goal_points=model.projective_points(1) @ G.T,
        cameras=recon.cameras,
        plane_at_infinity=G @ model.plane_at_infinity,
        warnings=warnings,
        uncertainty=covariance.plan_uncertainty,
        fit_rms_px=float(model.rms_px),
    )
