"""plan_trajectory: from two stereo views of the gripper to straight-path image trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.bundle_estimator import estimate_bundle
from drake_ibvs.geometry.degeneracy import (
    check_half_turn,
    check_planar_in_one_pose,
    input_degeneracy_warnings,
    noise_level_px,
)
from drake_ibvs.geometry.distortion import (
    distort_division,
    estimate_division_distortion,
    lens_distortion_evidence,
    lens_warning,
    undistort_division,
)
from drake_ibvs.geometry.estimate import Estimator, MotionEstimate, estimate_linear
from drake_ibvs.geometry.image_shift import image_shift
from drake_ibvs.geometry.lens_comparison import compare_lens_plans, transfer_plane
from drake_ibvs.geometry.outliers import inconsistent_points
from drake_ibvs.geometry.paper_estimators import estimate_full, estimate_reprojection
from drake_ibvs.geometry.reconstruction import Reconstruction, reconstruct
from drake_ibvs.geometry.screw import ScrewAnalysis, analyse_screw
from drake_ibvs.geometry.uncertainty import uncertainty_warning
from drake_ibvs.geometry.validation import (
    as_stereo_points,
    check_gripper_points,
    check_not_coplanar,
    check_views,
)
from drake_ibvs.geometry.view_synthesis import project, synthesize_views

#: Estimators by name; `plan_trajectory(method=None)` uses :data:`DEFAULT_METHOD`.
ESTIMATORS: dict[str, Estimator] = {
    "linear": estimate_linear,
    "reprojection": estimate_reprojection,
    "full": estimate_full,
    "bundle": estimate_bundle,
}
DEFAULT_METHOD = "bundle"
#: The motion is estimated from at most this many gripper points, spread over the images
#: (:func:`_spread_subset`). The bundle adjustment eliminates the points' coordinates
#: (:class:`~drake_ibvs.geometry.batched_lm.PointBlockJacobian`), so its time grows with
#: the point count rather than its cube; still, each point adds its residuals to every
#: start of the search. On a critical motion (a turntable) the angle needs every point of a
#: typical object; beyond a few dozen the views gain little. Every point is still
#: triangulated, enters F and is synthesised.
MAX_MOTION_POINTS = 40


def register_estimator(name: str, estimator: Estimator) -> None:
    """Make `estimator` selectable as `plan_trajectory(method=name)`."""
    ESTIMATORS[name] = estimator


@dataclass(frozen=True)
class PlanResult:
    """A planned straight-path image trajectory.

    Attributes:
        views: `(views + 1, 2, M, 2)` pixels of view k = 0..n, left then right image.
        knot_points: `(views + 1, 2, 2)` the knot point in each view (left, right).
        rotation_angle: the screw's rotation angle theta (rad), eq. 4.
        eigenvalues: `(4,)` complex eigenvalues of H scaled to det H = 1.
        F: `(3, 3)` fundamental matrix.
        H: `(4, 4)` projective motion in the canonical frame of F (P = [I|0]).
        method: the estimator used.
        reprojection_rms_px: RMS of eq. 13's residuals (goal points through H, initial
            points through H^-1), pixels.
        epipolar_rms_px: RMS symmetric epipolar distance of F's correspondences, pixels.
        kind: "general", "pure_rotation" or "pure_translation".
        warnings: what the plan should be trusted for, e.g. the pure-rotation fall-back to
            the screw path, a nearly planar gripper, a flat F, an epipole inside the
            gripper's image, a turn near 180 deg (:mod:`~drake_ibvs.geometry.degeneracy`),
            a large uncertainty (:mod:`~drake_ibvs.geometry.uncertainty`).
        rotation_angle_sd: standard deviation of rotation_angle (rad) from the covariance
            of the fit and the spread of the other fits its search found, weighted by their
            likelihood (:mod:`~drake_ibvs.geometry.uncertainty`); NaN if the method has none.
        view_sd_px: `(views + 1,)` per view, the largest standard deviation (px) of a point's
            position in either image, over the points the motion was fitted to; NaN if the
            method has none (with ``image_size``: in the undistorted image).
        distortion: the division model's k (in units of the image's half diagonal) the
            pixels were undistorted with before planning (``image_size``), else NaN (also
            where the lens plan's fit was poor and the pinhole plan was kept, with a warning).
    """

    views: np.ndarray
    knot_points: np.ndarray
    rotation_angle: float
    eigenvalues: np.ndarray
    F: np.ndarray
    H: np.ndarray
    method: str
    reprojection_rms_px: float
    epipolar_rms_px: float
    kind: str
    knot_index: int
    warnings: tuple[str, ...] = ()
    rotation_angle_sd: float = float("nan")
    view_sd_px: np.ndarray = field(default_factory=lambda: np.empty(0))
    distortion: float = float("nan")
    _screw: ScrewAnalysis | None = field(default=None, repr=False, compare=False)
    _estimate: MotionEstimate | None = field(default=None, repr=False, compare=False)
    _reconstruction: Reconstruction | None = field(default=None, repr=False, compare=False)

    def synthesize(self, fractions: np.ndarray) -> np.ndarray:
        """Views `(K, 2, M, 2)` at any `fractions` in [0, 1] of the way (0: initial)."""
        fractions = np.asarray(fractions, dtype=np.float64)
        if fractions.ndim != 1 or np.any((fractions < 0) | (fractions > 1)):
            raise DrakeIbvsError("fractions must be a 1-D array of values in [0, 1]")
        estimate = self._estimate
        return synthesize_views(
            self._screw,
            estimate.points,
            self.knot_index,
            estimate.goal_points[self.knot_index],
            fractions,
            estimate.cameras,
            along_screw=self._screw.plane_at_infinity is None,
        )


def _motion_reprojection_rms(estimate: MotionEstimate, images: np.ndarray) -> float:
    """RMS pixel residual of eq. 13 for the measured initial and goal images."""
    P, P2 = estimate.cameras
    forward = estimate.points @ estimate.H.T
    backward = estimate.goal_points @ np.linalg.inv(estimate.H).T
    residuals = np.concatenate(
        [
            project(P, forward) - images[1, 0],
            project(P2, forward) - images[1, 1],
            project(P, backward) - images[0, 0],
            project(P2, backward) - images[0, 1],
        ]
    )
    return float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))


def plan_trajectory(
    initial: np.ndarray,
    goal: np.ndarray,
    calibration: np.ndarray | None = None,
    extra_poses: Sequence[np.ndarray] | np.ndarray = (),
    views: int = 6,
    knot_index: int = 0,
    method: str | None = None,
    image_size: tuple[int, int] | None = None,
) -> PlanResult:
    """Image trajectories of a gripper moving on a straight 3-D path (Park & Chung 2003).

    Args:
        initial: `(2, M, 2)` pixels of the M >= 5 gripper points now (left, right image).
        goal: `(2, M, 2)` pixels of the same points at the goal.
        calibration: `(2, N, 2)` further left/right correspondences for F (any scene points).
        extra_poses: `(K, 2, M, 2)` stereo views of the gripper points at other poses.
        views: n; views k = 0..n are synthesised (k / n of the way).
        knot_index: the gripper point that moves on the straight line.
        method: an estimator of :data:`ESTIMATORS`; None picks the most accurate.
        image_size: (width, height) px of both images: estimate one radial distortion
            (the division model, centred in the image) from all the correspondences, plan on
            the undistorted pixels and map the views back (:mod:`~drake_ibvs.geometry.
            distortion`); the raw pixels are planned too, to start the lens plan's search and
            to compare with it (:mod:`~drake_ibvs.geometry.lens_comparison`), which about
            doubles the time. None: the pixels are taken as a pinhole camera's.

    Returns a :class:`PlanResult`. Raises DrakeIbvsError on bad or degenerate input.
    """
    if image_size is not None:
        return _plan_undistorted(
            initial, goal, calibration, extra_poses, views, knot_index, method, image_size
        )
    result = _plan_pinhole(initial, goal, calibration, extra_poses, views, knot_index, method)
    lens = lens_warning(lens_distortion_evidence(*_correspondences(
        initial, goal, calibration, extra_poses
    )))  # fmt: skip
    if lens:
        object.__setattr__(result, "warnings", result.warnings + (lens,))
    return result


def _correspondences(initial, goal, calibration, extra_poses) -> tuple[np.ndarray, np.ndarray]:
    """Every left and right pixel of the inputs, `(N, 2)` each (validated)."""
    initial = as_stereo_points(initial, "initial")
    sets = [initial, as_stereo_points(goal, "goal", initial.shape[1])]
    sets += [as_stereo_points(p, f"extra_poses[{i}]", initial.shape[1])
             for i, p in enumerate(extra_poses)]  # fmt: skip
    if calibration is not None:
        sets.append(as_stereo_points(calibration, "calibration"))
    left, right = (np.concatenate([points[side] for points in sets]) for side in (0, 1))
    return left, right


def _plan_pinhole(
    initial,
    goal,
    calibration,
    extra_poses,
    views,
    knot_index,
    method,
    seed_plan=None,
    half_turn: bool = True,
) -> PlanResult:
    """:func:`plan_trajectory` of pinhole pixels; `seed_plan`, a plan of the same gripper
    points in another frame, adds its plane at infinity to the bundle's starts. With
    `half_turn` False the plan is not yet checked for a half turn (:func:`_check_half_turn`,
    for a plan still to be compared with another)."""
    initial = as_stereo_points(initial, "initial")
    num_points = initial.shape[1]
    goal = as_stereo_points(goal, "goal", num_points)
    check_gripper_points(initial, "initial")
    check_gripper_points(goal, "goal")
    check_views(views, knot_index, num_points)
    extra = [
        as_stereo_points(pose, f"extra_poses[{i}]", num_points)
        for i, pose in enumerate(extra_poses)
    ]
    if calibration is not None:
        calibration = as_stereo_points(calibration, "calibration")
    method = DEFAULT_METHOD if method is None else method
    if method not in ESTIMATORS:
        raise DrakeIbvsError(f"unknown method {method!r}; choose one of {sorted(ESTIMATORS)}")

    images = np.stack([initial, goal, *extra])
    try:
        result = _plan(images, calibration, method, knot_index, seed_plan)
        synthesized = result.synthesize(np.arange(views + 1) / views)
    except (cv2.error, np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError) as error:
        raise DrakeIbvsError(
            f"the planner's numerics failed on these pixels ({type(error).__name__}: "
            f"{str(error).strip().splitlines()[-1]}); check the correspondences and that the "
            "coordinates are pixels of a sensible size"
        ) from None
    if not np.all(np.isfinite(synthesized)):
        raise DrakeIbvsError(
            "the planned views are not finite: the estimated motion sends the gripper "
            "through the plane at infinity; check the correspondences or give extra_poses"
        )
    object.__setattr__(result, "views", synthesized)
    object.__setattr__(result, "knot_points", synthesized[:, :, knot_index])
    _attach_uncertainty(result, result._estimate, np.arange(views + 1) / views)
    if half_turn:
        _check_half_turn(result)
    return result


def _check_half_turn(result: PlanResult) -> None:
    """Refuse `result` near a half turn, or add the warning (:func:`check_half_turn`)."""
    half_turn = check_half_turn(
        result.rotation_angle,
        result._screw.kind,
        result.epipolar_rms_px,
        result.rotation_angle_sd,
        result._estimate.fit_rms_px,
    )
    object.__setattr__(result, "warnings", result.warnings + tuple(half_turn))


def _plan_undistorted(
    initial, goal, calibration, extra_poses, views, knot_index, method, image_size
) -> PlanResult:
    """:func:`plan_trajectory` with the division model's distortion removed first.

    The raw pixels are planned first (a refusal there only leaves the lens plan without a
    seed and a comparison); the lens plan's refusal is the answer, but for a half turn,
    which is judged on the plan kept (a lens fit that missed may turn the wrong way).
    """
    try:
        width, height = (int(v) for v in image_size)
        valid = (width, height) == tuple(image_size) and width > 0 and height > 0
    except (TypeError, ValueError):
        valid = False
    if not valid:
        raise DrakeIbvsError(f"image_size must be (width, height) in px > 0, got {image_size!r}")
    initial = as_stereo_points(initial, "initial")
    goal = as_stereo_points(goal, "goal", initial.shape[1])
    extra = [as_stereo_points(p, f"extra_poses[{i}]", initial.shape[1])
             for i, p in enumerate(extra_poses)]  # fmt: skip
    if calibration is not None:
        calibration = as_stereo_points(calibration, "calibration")
    left, right = _correspondences(initial, goal, calibration, extra)
    k, _, _ = estimate_division_distortion(left, right, (width, height))

    def ideal(points):
        return None if points is None else undistort_division(points, k, (width, height))

    try:
        lens_free = _plan_pinhole(initial, goal, calibration, extra, views, knot_index, method)
    except DrakeIbvsError:
        lens_free = None
    result = _plan_pinhole(
        ideal(initial), ideal(goal), ideal(calibration), [ideal(p) for p in extra],
        views, knot_index, method, lens_free, half_turn=False,
    )  # fmt: skip
    seen = distort_division(result.views, k, (width, height))
    object.__setattr__(result, "views", seen)
    object.__setattr__(result, "knot_points", seen[:, :, knot_index])
    object.__setattr__(result, "distortion", k)
    keep_lens, warnings = compare_lens_plans(result, lens_free, k)
    if keep_lens:
        _check_half_turn(result)
    warnings = check_planar_in_one_pose(result._reconstruction) + warnings
    chosen = result if keep_lens else lens_free
    object.__setattr__(chosen, "warnings", chosen.warnings + tuple(warnings))
    return chosen


def _attach_uncertainty(result: PlanResult, estimate: MotionEstimate, fractions) -> None:
    """Fill `result`'s standard deviations, and warn when they are large."""
    if estimate.uncertainty is None:
        object.__setattr__(result, "view_sd_px", np.full(len(fractions), np.nan))
        return
    spread = estimate.uncertainty(fractions, result.knot_index)
    object.__setattr__(result, "rotation_angle_sd", spread.angle_sd)
    object.__setattr__(result, "view_sd_px", spread.view_sd_px)
    warning = uncertainty_warning(spread)
    if warning:
        object.__setattr__(result, "warnings", result.warnings + (warning,))


def _spread_subset(images: np.ndarray, first: int, count: int) -> np.ndarray:
    """Indices of `count` gripper points spread over `(J, 2, M, 2)` images, `first` first.

    Farthest-point sampling on each point's pixels in every view: each next point is the
    one farthest from those chosen. Sorted, so the order of the points is kept.
    """
    features = np.moveaxis(images, 2, 0).reshape(images.shape[2], -1)  # (M, J * 4)
    chosen = [first]
    distance = np.linalg.norm(features - features[first], axis=1)
    while len(chosen) < count:
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(features - features[chosen[-1]], axis=1))
    return np.sort(chosen)


def _estimate_from_subset(
    recon: Reconstruction, method: str, knot_index: int, seed_planes: list[np.ndarray]
) -> MotionEstimate:
    """The estimator's motion from at most :data:`MAX_MOTION_POINTS` gripper points, leaving
    out those that do not move rigidly with the others (:mod:`~drake_ibvs.geometry.outliers`;
    never the knot point), with a warning that names them.

    The other points keep their triangulation (the same frame and cameras), so the views
    of all of them can be synthesised. `seed_planes` (working frame) are further starts of
    the bundle's search (other estimators have none).
    """
    estimator = ESTIMATORS[method]
    if seed_planes and estimator is estimate_bundle:
        estimator = partial(estimate_bundle, seed_planes=seed_planes)
    num_points = recon.poses.shape[1]
    outliers, residuals = inconsistent_points(recon)
    outliers[knot_index] = False
    if num_points <= MAX_MOTION_POINTS and not outliers.any():
        return estimator(recon)
    kept = np.flatnonzero(~outliers)
    chosen = _spread_subset(
        recon.images[:, :, kept],
        int(np.searchsorted(kept, knot_index)),
        min(MAX_MOTION_POINTS, len(kept)),
    )
    subset = kept[chosen]
    estimate = estimator(
        replace(recon, poses=recon.poses[:, subset], images=recon.images[:, :, subset])
    )
    points, goal_points = recon.poses[0].copy(), recon.poses[1].copy()
    points[subset], goal_points[subset] = estimate.points, estimate.goal_points
    uncertainty = estimate.uncertainty
    if uncertainty is not None:  # its knot index counts the subset's points

        def uncertainty(fractions, knot, inner=estimate.uncertainty):
            return inner(fractions, int(np.searchsorted(subset, knot)))

    warnings = estimate.warnings
    if outliers.any():
        names = ", ".join(str(i) for i in np.flatnonzero(outliers))
        warnings = warnings + (
            f"gripper points {names} do not move rigidly with the others (they are "
            f"{np.min(residuals[outliers]):.1f} px or more off the others' motion, against an "
            f"image noise of {noise_level_px(recon):.2f} px): the motion is estimated without "
            "them, and their views follow it; check their tracks",
        )
    return replace(
        estimate,
        points=points,
        goal_points=goal_points,
        uncertainty=uncertainty,
        warnings=warnings,
    )


def _seed_planes(recon: Reconstruction, seed_plan: PlanResult | None) -> list[np.ndarray]:
    """`seed_plan`'s plane at infinity in the frame of `recon` (same gripper points)."""
    if seed_plan is None or seed_plan._reconstruction is None:
        return []
    plane = seed_plan._estimate.plane_at_infinity
    if plane is None:
        return []
    mapped = transfer_plane(seed_plan._reconstruction.poses, recon.poses, plane)
    return [] if mapped is None else [mapped]


def _plan(
    images: np.ndarray,
    calibration: np.ndarray | None,
    method: str,
    knot_index: int,
    seed_plan: PlanResult | None = None,
) -> PlanResult:
    """The plan of `(J, 2, M, 2)` validated pixels, without its views."""
    shift = image_shift(images, calibration)
    if shift is None:
        recon = reconstruct(images, calibration)
    else:
        recon = reconstruct(
            shift.shift(images), None if calibration is None else shift.shift(calibration)
        )
    epipolar_rms_px = recon.epipolar_rms_px * (1.0 if shift is None else shift.unit)
    check_not_coplanar(images[0], "initial", epipolar_rms_px)
    check_not_coplanar(images[1], "goal", epipolar_rms_px)
    warnings = input_degeneracy_warnings(recon)
    estimate = _estimate_from_subset(recon, method, knot_index, _seed_planes(recon, seed_plan))
    screw = analyse_screw(estimate.H, estimate.plane_at_infinity)
    warnings += estimate.warnings
    if screw.kind == "pure_rotation" and screw.plane_at_infinity is None:
        warnings.append(
            "the motion is a pure rotation, which does not fix the plane at infinity: the "
            "views follow the screw (every point on its arc about the rotation axis) instead "
            "of a straight knot-point path; give extra_poses to plan the straight path"
        )
    kind = "pure_rotation" if screw.plane_at_infinity is None else screw.kind
    F, H = recon.F, recon.frame.T @ estimate.H @ recon.frame
    if shift is not None:  # (the uncertainty is in the shifted frame's units: left out)
        estimate = replace(
            estimate,
            cameras=shift.cameras(*estimate.cameras),
            uncertainty=None,
            fit_rms_px=estimate.fit_rms_px * shift.unit,
        )
        F, H = shift.fundamental(F), shift.motion(H, F)
    return PlanResult(
        views=np.empty(0),
        knot_points=np.empty(0),
        rotation_angle=screw.theta,
        eigenvalues=screw.eigenvalues,
        F=F,
        H=H,
        method=method,
        reprojection_rms_px=_motion_reprojection_rms(estimate, images),
        epipolar_rms_px=epipolar_rms_px,
        kind=kind,
        knot_index=knot_index,
        warnings=tuple(warnings),
        _screw=screw,
        _estimate=estimate,
        _reconstruction=recon,
    )
