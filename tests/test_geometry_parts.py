"""The planner's building blocks, each against its defining property (no synthetic planner run).

Points and cameras are random; every projective quantity is checked after a random change of
projective frame, since only projective invariants may be relied on.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drake_ibvs.geometry import DrakeIbvsError
from drake_ibvs.geometry import bundle_adjustment as bundle
from drake_ibvs.geometry.epipolar import (
    canonical_cameras,
    estimate_fundamental,
    symmetric_epipolar_distance,
)
from drake_ibvs.geometry.knots import (
    cross_ratio,
    knot_points,
    knot_points_cross_ratio,
    translate_by_line_intersection,
    translation_elation,
)
from drake_ibvs.geometry.screw import analyse_screw
from drake_ibvs.geometry.triangulation import triangulate
from drake_ibvs.geometry.view_synthesis import project


def _rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return cv2.Rodrigues(axis / np.linalg.norm(axis) * angle)[0]


def _rig(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Two `(3, 4)` cameras ~0.4 m apart looking at the origin from ~1 m."""
    K = np.array([[400.0, 0.3, 150.0], [0.0, 410.0, 148.0], [0.0, 0.0, 1.0]])
    cameras = []
    for x in (-0.2, 0.2):
        centre = np.array([x, 0.0, -1.0]) + 0.02 * rng.normal(size=3)
        R = _rotation(rng, 0.02)
        cameras.append(K @ np.hstack([R, -(R @ centre)[:, None]]))
    return cameras[0], cameras[1]


def _random_homography(rng: np.random.Generator) -> np.ndarray:
    return np.eye(4) + 0.3 * rng.normal(size=(4, 4))


@pytest.fixture
def scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    P, P2 = _rig(rng)
    X = np.column_stack([rng.uniform(-0.3, 0.3, size=(40, 3)), np.ones(40)])
    return P, P2, X


def test_fundamental_matrix_is_exact_on_exact_correspondences(scene) -> None:
    P, P2, X = scene
    left, right = project(P, X), project(P2, X)
    F = estimate_fundamental(left, right)
    assert symmetric_epipolar_distance(F, left, right).max() < 1e-8
    assert abs(np.linalg.det(F)) < 1e-12 and np.isclose(np.linalg.norm(F), 1.0)


def test_robust_fundamental_matrix_rejects_outliers(scene) -> None:
    P, P2, X = scene
    left, right = project(P, X), project(P2, X)
    right[:6] += np.random.default_rng(0).uniform(20, 40, size=(6, 2))  # 15 % gross outliers
    inliers = slice(6, None)
    plain = estimate_fundamental(left, right)
    robust = estimate_fundamental(left, right, method="ransac")
    assert symmetric_epipolar_distance(plain, left[inliers], right[inliers]).mean() > 0.5
    assert symmetric_epipolar_distance(robust, left[inliers], right[inliers]).max() < 1e-6


def test_too_few_correspondences_and_unknown_method_raise(scene) -> None:
    P, P2, X = scene
    left, right = project(P, X), project(P2, X)
    with pytest.raises(DrakeIbvsError, match="at least 8"):
        estimate_fundamental(left[:7], right[:7])
    with pytest.raises(DrakeIbvsError, match="unknown fundamental-matrix method"):
        estimate_fundamental(left, right, method="magic")


def test_canonical_cameras_reproduce_the_images_projectively(scene) -> None:
    P, P2, X = scene
    left, right = project(P, X), project(P2, X)
    Pc, P2c = canonical_cameras(estimate_fundamental(left, right))
    for F_option in (None, estimate_fundamental(left, right)):
        Y = triangulate(Pc, P2c, left, right, F_option)
        np.testing.assert_allclose(project(Pc, Y), left, atol=1e-6)
        np.testing.assert_allclose(project(P2c, Y), right, atol=1e-6)
        assert np.all(Y @ Pc[2] > 0)  # oriented in front of the first camera


def test_cross_ratio_is_projectively_invariant() -> None:
    rng = np.random.default_rng(1)
    a, b = np.r_[rng.normal(size=3), 1.0], np.r_[rng.normal(size=3), 1.0]
    points = [a + t * (b - a) for t in (0.0, 0.3, 1.0, 2.5)]
    T = _random_homography(rng)
    moved = [T @ p * s for p, s in zip(points, (2.0, -1.0, 0.5, 3.0), strict=True)]
    assert np.isclose(cross_ratio(*points), cross_ratio(*moved), rtol=1e-9)


def test_knot_points_by_cross_ratio_match_the_closed_form_and_the_metric_truth() -> None:
    rng = np.random.default_rng(2)
    G0, Gn = np.r_[rng.normal(size=3), 1.0], np.r_[rng.normal(size=3), 1.0]
    fractions = np.array([0.0, 0.2, 0.5, 0.9, 1.0])
    truth = np.array([G0 + f * (Gn - G0) for f in fractions])
    T = _random_homography(rng)  # a projective frame: pi_inf = T^-T (0, 0, 0, 1)
    plane = np.linalg.inv(T).T @ np.array([0.0, 0.0, 0.0, 1.0])
    start, end = T @ G0, -2.0 * (T @ Gn)
    for construction in (knot_points_cross_ratio, knot_points):
        points = construction(start, end, plane, fractions) @ np.linalg.inv(T).T
        np.testing.assert_allclose(points[:, :3] / points[:, 3:], truth[:, :3], atol=1e-9)


def test_fig3_line_intersection_translation_equals_the_elation() -> None:
    rng = np.random.default_rng(4)
    T = _random_homography(rng)
    plane = np.linalg.inv(T).T @ np.array([0.0, 0.0, 0.0, 1.0])
    Y = np.column_stack([rng.normal(size=(6, 3)), np.ones(6)])
    source, target = Y[0], np.r_[Y[0, :3] + rng.normal(size=3), 1.0]
    Y[1, :3] = Y[0, :3] + 0.7 * (target[:3] - Y[0, :3])  # one point on the line itself
    points = Y @ T.T
    by_lines = translate_by_line_intersection(points, T @ source, T @ target, plane)
    by_elation = points @ translation_elation(T @ source, T @ target, plane).T
    by_elation /= np.linalg.norm(by_elation, axis=1, keepdims=True)
    cosine = np.abs(np.einsum("ij,ij->i", by_lines, by_elation))
    np.testing.assert_allclose(cosine, 1.0, atol=1e-12)
    moved = by_lines @ np.linalg.inv(T).T
    np.testing.assert_allclose(moved[:, :3] / moved[:, 3:], Y[:, :3] + target[:3] - source[:3])


@pytest.mark.parametrize(
    ("angle", "axial", "kind"),
    [(1.2, 0.3, "general"), (2.9, 0.0, "pure_rotation"), (0.0, 0.4, "pure_translation")],
)
def test_screw_analysis_recovers_theta_kind_and_plane(angle, axial, kind) -> None:
    rng = np.random.default_rng(5)
    R = _rotation(rng, angle) if angle else np.eye(3)
    axis = cv2.Rodrigues(R)[0].ravel()
    axis = axis / np.linalg.norm(axis) if angle else rng.normal(size=3)
    point_on_axis = rng.normal(size=3)
    D = np.eye(4)
    D[:3, :3] = R
    D[:3, 3] = point_on_axis - R @ point_on_axis + axial * axis / np.linalg.norm(axis)
    T = _random_homography(rng)
    screw = analyse_screw(-3.0 * T @ D @ np.linalg.inv(T))  # any scale, either sign
    assert screw.kind == kind
    assert abs(screw.theta - angle) < 1e-9
    ideal = np.array([1, 1, np.exp(1j * angle), np.exp(-1j * angle)])
    np.testing.assert_allclose(
        np.sort_complex(screw.eigenvalues), np.sort_complex(ideal), atol=1e-6
    )
    if kind == "pure_rotation":
        assert screw.plane_at_infinity is None  # one rotation does not fix it
    else:
        plane = np.linalg.inv(T).T @ np.array([0.0, 0.0, 0.0, 1.0])
        assert abs(abs(screw.plane_at_infinity @ plane) / np.linalg.norm(plane) - 1) < 1e-9


def test_a_reflection_is_not_a_displacement() -> None:
    with pytest.raises(DrakeIbvsError, match="not a displacement"):
        analyse_screw(np.diag([1.0, 1.0, -1.0, 1.0]))


@pytest.mark.parametrize(
    ("prior_weight", "with_frame_prior"), [(0.0, False), (3.0, False), (0.0, True), (3.0, True)]
)
def test_bundle_jacobian_matches_finite_differences(
    prior_weight: float, with_frame_prior: bool
) -> None:
    rng = np.random.default_rng(0)
    J, M = 3, 5
    frame_prior = (
        bundle.ImageFramePrior(np.array([[150.0, 140.0], [160.0, 150.0]]), 300.0, 5.0, 2.0)
        if with_frame_prior
        else None
    )
    problem = bundle._Problem(
        rng.normal(size=(3, 3)),
        rng.normal(size=3),
        rng.normal(size=(J, 2, M, 2)),
        prior_weight,
        frame_prior,
    )
    K = np.array([[300.0, 2.0, 150.0], [0.0, 310.0, 140.0], [0.0, 0.0, 1.0]])
    x = problem.pack(
        K,
        1e-3 * rng.normal(size=3),
        0.5 * rng.normal(size=(J - 1, 3)),
        0.1 * rng.normal(size=(J - 1, 3)),
        0.1 * rng.normal(size=(M, 3)) + [0.0, 0.0, 1.0],
    )
    _, jacobian = problem.evaluate(x, True)
    numeric = np.empty_like(jacobian)
    for k in range(len(x)):
        step = 1e-6 * max(1.0, abs(x[k]))
        plus, minus = x.copy(), x.copy()
        plus[k] += step
        minus[k] -= step
        numeric[:, k] = (problem.evaluate(plus, False) - problem.evaluate(minus, False)) / (
            2 * step
        )
    assert np.abs(jacobian - numeric).max() < 1e-6 * np.abs(numeric).max()


def _model(K: np.ndarray, rms: float) -> bundle.EuclideanModel:
    R = cv2.Rodrigues(np.array([0.3, -0.2, 0.5]))[0]
    return bundle.EuclideanModel(
        K, np.zeros(3), np.array([np.eye(3), R]), np.zeros((2, 3)), np.zeros((5, 3)), rms
    )


def test_implausibility_is_zero_for_square_pixels_and_grows_with_skew() -> None:
    B, e2 = np.eye(3), np.array([1.0, 0.0, 0.0])  # right camera = left camera, shifted
    square = np.array([[400.0, 0.0, 150.0], [0.0, 400.0, 150.0], [0.0, 0.0, 1.0]])
    skewed = square + np.array([[0.0, 80.0, 0.0], [0.0, 40.0, 0.0], [0.0, 0.0, 0.0]])
    assert bundle.intrinsics_implausibility(_model(square, 0.5), B, e2) < 1e-6
    assert bundle.intrinsics_implausibility(_model(skewed, 0.5), B, e2) > 0.02
    cameras = (np.hstack([np.eye(3), np.zeros((3, 1))]), np.column_stack([B, e2]))
    # among equally good fits the square-pixel one wins; a much better fit wins regardless
    chosen = bundle.most_plausible([_model(skewed, 0.50), _model(square, 0.55)], cameras, 1.2)
    assert chosen.K[0, 1] == 0.0
    chosen = bundle.most_plausible([_model(skewed, 0.30), _model(square, 0.55)], cameras, 1.2)
    assert chosen.K[0, 1] == 80.0


def test_batched_levenberg_marquardt_solves_each_problem_and_leaves_solved_ones_alone() -> None:
    """Rosenbrock's residuals from three starts, one of them already at the minimum."""
    from drake_ibvs.geometry.batched_lm import batched_levenberg_marquardt

    calls = []

    def rosenbrock(x: np.ndarray, with_jacobian: bool):
        calls.append(len(x))
        residuals = np.column_stack([10 * (x[:, 1] - x[:, 0] ** 2), 1 - x[:, 0]])
        if not with_jacobian:
            return residuals
        jacobian = np.zeros((len(x), 2, 2))
        jacobian[:, 0, 0], jacobian[:, 0, 1], jacobian[:, 1, 0] = -20 * x[:, 0], 10.0, -1.0
        return residuals, jacobian

    starts = np.array([[-1.2, 1.0], [2.0, -1.0], [1.0, 1.0]])
    x, cost = batched_levenberg_marquardt(rosenbrock, starts, 200, tolerance=1e-14)
    np.testing.assert_allclose(x, np.ones((3, 2)), atol=1e-6)
    assert np.all(cost < 1e-12)
    assert np.array_equal(x[2], starts[2])  # no step can improve a solved start
    assert min(calls) < len(starts)  # finished starts drop out of the batch


def _bundle_problem(num_points: int, rng: np.random.Generator):
    """A bundle problem of two poses and `num_points` points, and three starts near its
    exact solution."""
    problem = bundle._Problem(
        np.eye(3) + 0.1 * rng.normal(size=(3, 3)), np.array([1.0, 0.1, 0.0]),
        np.zeros((2, 2, num_points, 2)), 3.0,
    )  # fmt: skip
    K = np.array([[300.0, 2.0, 150.0], [0.0, 310.0, 140.0], [0.0, 0.0, 1.0]])
    truth = problem.pack(
        K, 1e-3 * rng.normal(size=3), 0.5 * rng.normal(size=(1, 3)),
        0.1 * rng.normal(size=(1, 3)), 0.1 * rng.normal(size=(num_points, 3)) + [0, 0, 1.0],
    )  # fmt: skip
    pixels = problem.evaluate(truth, False)[: problem.images.size]
    problem.images = pixels.reshape(problem.images.shape) + 0.3 * rng.normal(
        size=problem.images.shape
    )
    starts = truth + 1e-3 * np.abs(truth) * rng.normal(size=(3, len(truth)))
    return problem, starts


def test_point_blocks_assemble_the_dense_jacobian_and_solve_the_same_step() -> None:
    from drake_ibvs.geometry.batched_lm import _BlockNormalEquations, _DenseNormalEquations

    problem, starts = _bundle_problem(12, np.random.default_rng(1))
    residuals, blocks = problem.evaluate_blocks(starts, True)
    dense = problem.evaluate_batch(starts, True)[1]
    np.testing.assert_array_equal(blocks.dense(), dense)
    # every pixel row of a point has its three columns, and no other point's
    point_columns = dense[:, : problem.images.size, 14:].reshape(3, -1, 12, 3)
    assert np.count_nonzero(np.abs(point_columns).sum(axis=-1), axis=-1).max() == 1
    damping = np.array([1e-3, 1.0, 1e3])
    (block_step, block_fall), (dense_step, dense_fall) = (
        _BlockNormalEquations.of(blocks, residuals).step(damping),
        _DenseNormalEquations.of(dense, residuals).step(damping),
    )
    np.testing.assert_allclose(block_step, dense_step, rtol=1e-7, atol=1e-9 * np.abs(starts).max())
    # the predicted fall is |r|^2 - |r - J step|^2 of the linearisation
    linearised = residuals - (dense @ dense_step[..., None])[..., 0]
    exact_fall = np.sum(residuals**2, axis=1) - np.sum(linearised**2, axis=1)
    np.testing.assert_allclose(dense_fall, exact_fall, rtol=1e-6)
    np.testing.assert_allclose(block_fall, dense_fall, rtol=1e-6)
    assert np.all(dense_fall > 0)


def test_levenberg_marquardt_by_point_blocks_reaches_the_dense_solution(monkeypatch) -> None:
    from drake_ibvs.geometry import batched_lm

    problem, starts = _bundle_problem(30, np.random.default_rng(2))
    by_blocks = batched_lm.batched_levenberg_marquardt(problem.evaluate_blocks, starts, 50)
    dense = batched_lm.batched_levenberg_marquardt(problem.evaluate_batch, starts, 50)
    monkeypatch.setattr(batched_lm, "BLOCK_SOLVE_MIN_WORK", np.inf)  # blocks, solved dense
    assembled = batched_lm.batched_levenberg_marquardt(problem.evaluate_blocks, starts, 50)
    for x, cost in (by_blocks, assembled):
        np.testing.assert_allclose(cost, dense[1], rtol=1e-9)
        np.testing.assert_allclose(x, dense[0], rtol=1e-6, atol=1e-9)
    start_cost = np.sum(problem.evaluate_batch(starts, False) ** 2, axis=1)
    assert np.all(dense[1] < 0.8 * start_cost)  # all three at one optimum
    assert np.ptp(dense[1]) < 1e-3 * dense[1].min()


def test_a_staged_evaluation_builds_the_jacobian_only_for_steps_taken() -> None:
    """The same fits as with the Jacobian at every trial, and fewer Jacobians built."""
    from drake_ibvs.geometry import batched_lm

    problem, starts = _bundle_problem(8, np.random.default_rng(5))
    starts = 2.0 * starts[:1]  # one start far off: some of its steps are refused
    built: list[int] = []

    def staged(x):
        residuals, jacobian_of = problem.evaluate_staged(x)
        return residuals, lambda: built.append(len(x)) or jacobian_of()

    evaluations: list[int] = []

    def plain(x, with_jacobian):
        evaluations.append(len(x))
        return problem.evaluate_blocks(x, with_jacobian)

    x, cost = batched_lm.batched_levenberg_marquardt(batched_lm.Staged(staged), starts, 40)
    x_plain, cost_plain = batched_lm.batched_levenberg_marquardt(plain, starts, 40)
    np.testing.assert_array_equal(x, x_plain)
    np.testing.assert_array_equal(cost, cost_plain)
    assert len(built) < len(evaluations)


def test_levenberg_marquardt_ends_a_start_when_its_stopping_rule_says_so() -> None:
    """A start that the rule ends stops where it is, the others go on as without the rule."""
    from drake_ibvs.geometry import batched_lm

    problem, starts = _bundle_problem(8, np.random.default_rng(4))
    calls: list[tuple[int, np.ndarray]] = []

    def first_after_three(iteration, x, cost):
        calls.append((iteration, cost.copy()))
        return np.arange(len(cost)) == 0 if iteration >= 3 else np.zeros(len(cost), bool)

    x, cost = batched_lm.batched_levenberg_marquardt(
        problem.evaluate_blocks, starts, 40, done=first_after_three
    )
    _, three_steps = batched_lm.batched_levenberg_marquardt(problem.evaluate_blocks, starts, 3)
    _, free = batched_lm.batched_levenberg_marquardt(problem.evaluate_blocks, starts, 40)
    assert [iteration for iteration, _ in calls[:3]] == [1, 2, 3]
    assert cost[0] == three_steps[0] and cost[0] > free[0]
    np.testing.assert_array_equal(cost[1:], free[1:])
    assert calls[-1][1].shape == (3,)  # the rule sees every start's cost


def test_plane_search_whitens_the_thin_projective_point_cloud() -> None:
    """In F's projective frame the gripper is a pancake; the search frame makes it round."""
    from drake_ibvs.geometry.plane_search import _whitening_frame

    rng = np.random.default_rng(3)
    flat = rng.normal(size=(10, 3)) * [300.0, 40.0, 0.05] + [150.0, 120.0, 2.0]
    X = np.column_stack([flat, np.ones(10)]) * rng.uniform(0.5, 2.0, (10, 1))
    Z = X @ _whitening_frame(X[None]).T
    Z = Z[:, :3] / Z[:, 3:]
    np.testing.assert_allclose(Z.mean(axis=0), 0, atol=1e-9)
    np.testing.assert_allclose(Z.T @ Z / len(Z), np.eye(3), atol=1e-9)


def _projective_to_true(X_projective: np.ndarray, X_true: np.ndarray) -> np.ndarray:
    """The `(4, 4)` T with X_true ~ T X_projective, by DLT over `(K, 4)` point pairs."""
    rows = []
    for x, y in zip(X_projective, X_true, strict=True):
        for i in range(3):
            row = np.zeros(16)
            row[4 * i : 4 * i + 4] = y[3] * x
            row[12:] = -y[i] * x
            rows.append(row)
    return np.linalg.svd(np.array(rows))[2][-1].reshape(4, 4)


def test_scene_points_leave_the_true_plane_at_infinity_on_one_side(scene) -> None:
    """Calibration points join the gripper points in the quasi-affine test; outliers don't."""
    from drake_ibvs.geometry.reconstruction import reconstruct

    P, P2, X = scene
    gripper, calibration = X[:5], X[5:]
    image = np.stack([project(P, gripper), project(P2, gripper)])
    calibration_images = np.stack([project(P, calibration), project(P2, calibration)])
    calibration_images[1, :3] += [[40.0, -30.0], [-35.0, 45.0], [50.0, 50.0]]  # outliers
    recon = reconstruct(np.stack([image, image]), calibration_images, "ransac")
    assert len(recon.scene_points) == len(calibration) - 3
    working = np.vstack([recon.poses[0], recon.scene_points])
    T = _projective_to_true(working, np.vstack([gripper, calibration[3:]]))
    plane_at_infinity = T.T @ np.array([0.0, 0.0, 0.0, 1.0])
    assert bundle.quasi_affine(plane_at_infinity, working)
    through_the_scene = np.linalg.svd(recon.scene_points[:3])[2][-1]
    assert not bundle.quasi_affine(through_the_scene, working)


def test_square_pixel_prior_measures_skew_and_aspect_of_each_camera() -> None:
    """The prior's residuals are the relative skew and aspect of K, whatever R and scale."""
    rng = np.random.default_rng(3)
    J, M = 2, 5
    problem = bundle._Problem(
        rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=(J, 2, M, 2)), 2.0
    )
    fx, fy, s = 400.0, 420.0, 3.0
    skewed = np.array([[fx, s, 150.0], [0.0, fy, 140.0], [0.0, 0.0, 1.0]])
    square = np.array([[fx, 0.0, 150.0], [0.0, fx, 140.0], [0.0, 0.0, 1.0]])
    R = cv2.Rodrigues(np.array([0.3, -0.2, 0.5]))[0]
    cameras = np.stack([np.stack([skewed @ R, 2.5 * square @ R.T])])  # (1, 2, 3, 3)
    residuals, _ = problem._prior(cameras)
    trace = fx**2 + s**2 + fy**2
    expected = 2.0 * np.array([2 * s * fy / trace, (fx**2 + s**2 - fy**2) / trace, 0.0, 0.0])
    np.testing.assert_allclose(residuals[0], expected, atol=1e-12)


def test_image_frame_prior_measures_principal_point_and_focal_length() -> None:
    """The frame prior's residuals: (principal point - centre) / size and log(f / size)."""
    rng = np.random.default_rng(4)
    J, M = 2, 5
    centres = np.array([[150.0, 140.0], [155.0, 145.0]])
    frame = bundle.ImageFramePrior(centres, 300.0, centre_weight=5.0, focal_weight=2.0)
    problem = bundle._Problem(
        rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=(J, 2, M, 2)), 0.0, frame
    )
    f, cx, cy = 450.0, 170.0, 130.0
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    R = cv2.Rodrigues(np.array([-0.4, 0.1, 0.2]))[0]
    cameras = np.stack([np.stack([K @ R, 3.0 * K])])  # (1, 2, 3, 3): scale does not matter
    residuals, _ = problem._prior(cameras)
    for camera, terms in enumerate(residuals[0].reshape(2, 3)):
        expected = [
            5.0 * (cx - centres[camera, 0]) / 300.0,
            5.0 * (cy - centres[camera, 1]) / 300.0,
            2.0 * np.log(f / 300.0),
        ]
        np.testing.assert_allclose(terms, expected, atol=1e-12)


def test_image_frame_prior_is_taken_from_the_pixels_seen(scene) -> None:
    """Centre: the middle of each camera's points; size: their extent; weights ~ the noise."""
    from drake_ibvs.geometry.bundle_estimator import _image_frame_prior
    from drake_ibvs.geometry.reconstruction import reconstruct

    P, P2, X = scene
    gripper, calibration = X[:5], X[5:]
    image = np.stack([project(P, gripper), project(P2, gripper)])
    calibration_images = np.stack([project(P, calibration), project(P2, calibration)])
    recon = reconstruct(np.stack([image, image]), calibration_images)
    prior = _image_frame_prior(recon, (5.0, 1.0))
    seen = np.concatenate([image, calibration_images], axis=1)  # (2, K, 2)
    low, high = seen.min(axis=1), seen.max(axis=1)
    np.testing.assert_allclose(prior.centres, 0.5 * (low + high), atol=1e-6)
    np.testing.assert_allclose(prior.size, np.mean(np.max(high - low, axis=1)), rtol=1e-9)
    # Exact images: F's epipolar RMS, and so the prior's weight, vanish.
    assert prior.centre_weight == pytest.approx(5.0 * recon.epipolar_rms_px)
    assert prior.centre_weight < 1e-6 and prior.focal_weight < 1e-6
