"""The paper's nonlinear estimators of H (eq. 13 `reprojection`, eq. 17 `full`).

Checked here: the analytic Jacobians of every residual block (C1 forward and backward, the
gauge, C2 with its unknown c, C3) against central differences; the closed-form adjugate;
that the residuals are the costs of eqs. 13, 15 and 16; that noise-free tasks are reproduced
through `plan_trajectory` by both methods; that under ±1 px noise + rounding `full` beats
`linear` on the eigenvalue deviation of the paper's Table I; and the errors a user can cause
(a start with det H <= 0, bad weights).
"""

from __future__ import annotations

from dataclasses import replace
from itertools import permutations

import numpy as np
import pytest

from drake_ibvs.geometry import DrakeIbvsError, plan_trajectory
from drake_ibvs.geometry.estimate import estimate_linear
from drake_ibvs.geometry.motion import estimate_motion_linear, normalising_similarity
from drake_ibvs.geometry.paper_estimators import (
    DEFAULT_W1,
    DEFAULT_W2,
    MotionProblem,
    adjugate4,
    estimate_full,
    estimate_reprojection,
    evaluate,
    make_full_estimator,
    refine_motion,
    residuals_and_jacobian,
)
from drake_ibvs.geometry.planner import ESTIMATORS
from drake_ibvs.geometry.reconstruction import Reconstruction, reconstruct
from drake_ibvs.testing.synthetic_tasks import PlanningTask, random_task

#: The paper-like task of benchmarks/planner.py (5 points, 21 + 10 points for F).
TASK_ARGS = {"rotation_deg": (40.0, 170.0), "translation_mm": (300.0, 500.0)}
PERMS = np.array(list(permutations(range(4))))


def _task(seed: int, **kwargs: object) -> PlanningTask:
    return random_task(np.random.default_rng([20250, seed]), **{**TASK_ARGS, **kwargs})


def _reconstruction(task: PlanningTask, noise: float | None, seed: int = 0) -> Reconstruction:
    """Reconstruction from exact images (noise None) or uniform noise + rounding."""
    if noise is None:
        measured = task.measure(0.0, rounding=False)
    else:
        measured = task.measure(noise, np.random.default_rng([7, seed]), rounding=True)
    images = np.stack([measured.initial, measured.goal, *measured.extra_poses])
    return reconstruct(images, measured.calibration)


def _similarity(recon: Reconstruction) -> np.ndarray:
    """`(4, 4)` T of the normalised frame X~ = T X that refine_motion works in (centroid of
    the initial and goal points at 0, mean distance sqrt(3)): H~ = T H T^-1 is O(1)."""
    return normalising_similarity(np.vstack([recon.poses[0], recon.poses[1]]))


def _problem(recon: Reconstruction, w1: float, w2: float, with_c: bool) -> MotionProblem:
    """The goal motion's least-squares problem in the normalised frame (:func:`_similarity`)."""
    X, Y = recon.poses[0], recon.poses[1]
    T = _similarity(recon)
    return MotionProblem(
        points=X @ T.T,
        goal_points=Y @ T.T,
        cameras=np.stack(recon.cameras) @ np.linalg.inv(T),
        initial_px=recon.images[0],
        goal_px=recon.images[1],
        w1=w1,
        w2=w2,
        with_c=with_c,
    )


def _start(
    problem: MotionProblem, rng: np.random.Generator, c: float = 0.3, perturbation: float = 0.01
) -> np.ndarray:
    """`(16,)` or `(17,)`: the DLT scaled to det 1, each entry perturbed by ~`perturbation`
    (relative), then c if the problem has it."""
    H = _unit_det(estimate_motion_linear(problem.points, problem.goal_points))
    H = H * (1.0 + perturbation * rng.standard_normal((4, 4)))
    assert np.linalg.det(H) > 0
    return np.r_[H.ravel(), c] if problem.with_c else H.ravel()


def _unit_det(H: np.ndarray) -> np.ndarray:
    """H scaled to |det H| = 1 with tr H >= 0."""
    H = H / abs(np.linalg.det(H)) ** 0.25
    return -H if np.trace(H) < 0 else H


def _central_differences(x: np.ndarray, problem: MotionProblem) -> np.ndarray:
    columns = []
    for i in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[i]))
        step = np.zeros_like(x)
        step[i] = h
        plus = evaluate(x + step, problem, with_jacobian=False)[0]
        minus = evaluate(x - step, problem, with_jacobian=False)[0]
        columns.append((plus - minus) / (2 * h))
    return np.column_stack(columns)


def _eigenvalue_deviation(H: np.ndarray, theta: float | np.ndarray) -> float:
    """RMS distance of det-normalised H's eigenvalues from {1, 1, e^(+-i theta)} (Table I),
    the optimal matching of the two sets; with an array of theta, the smallest over them."""
    lam = np.linalg.eigvals(_unit_det(H))
    theta = np.atleast_1d(theta)[:, None]
    ideal = np.hstack([np.ones((len(theta), 2)), np.exp(1j * theta), np.exp(-1j * theta)])
    gaps = np.abs(lam[PERMS][None, :, :] - ideal[:, None, :]) ** 2  # (angles, 24, 4)
    return float(np.sqrt(gaps.mean(axis=2)).min())


# --------------------------------------------------------------------------- adjugate


def test_adjugate_matches_det_times_inverse() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        A = rng.standard_normal((4, 4)) * rng.uniform(0.1, 10.0)
        adj, det = adjugate4(A)
        assert det == pytest.approx(np.linalg.det(A), rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(adj, det * np.linalg.inv(A), rtol=1e-9, atol=1e-12)


def test_adjugate_of_singular_matrix() -> None:
    """adj(A) A = 0 when det A = 0 (what eq. 16's derivative needs at its solution)."""
    rng = np.random.default_rng(2)
    A = rng.standard_normal((4, 4))
    A[3] = A[0] - 2 * A[1]
    adj, det = adjugate4(A)
    assert abs(det) < 1e-12
    np.testing.assert_allclose(adj @ A, 0.0, atol=1e-12)
    np.testing.assert_allclose(A @ adj, 0.0, atol=1e-12)
    assert np.linalg.matrix_rank(adj) == 1
    # the adjugate is the derivative of the determinant: d det = tr(adj(A) dA)
    dA = rng.standard_normal((4, 4))
    h = 1e-7
    numeric = (np.linalg.det(A + h * dA) - np.linalg.det(A - h * dA)) / (2 * h)
    assert np.trace(adj @ dA) == pytest.approx(numeric, rel=1e-6)


# --------------------------------------------------------------------------- residuals


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("with_c", [False, True])
def test_jacobian_matches_central_differences(seed: int, with_c: bool) -> None:
    """At a generic point (the exact motion perturbed by ~3 %, c = 0.3), every block."""
    recon = _reconstruction(_task(seed), noise=None)
    problem = _problem(recon, w1=3.0, w2=50.0, with_c=with_c)
    x = _start(problem, np.random.default_rng(seed), perturbation=0.03)
    residuals, jacobian = residuals_and_jacobian(x, problem)
    assert residuals.shape == (problem.num_residuals,)
    assert jacobian.shape == (problem.num_residuals, problem.num_params)
    numeric = _central_differences(x, problem)
    m = len(problem.points)
    blocks = {
        "C1 forward": slice(0, 4 * m),
        "C1 backward": slice(4 * m, 8 * m),
        "gauge": slice(8 * m, 8 * m + 1),
    }
    if with_c:
        blocks["C2"] = slice(8 * m + 1, 8 * m + 17)
        blocks["C3"] = slice(8 * m + 17, 8 * m + 18)
    for name, rows in blocks.items():
        scale = np.abs(numeric[rows]).max()
        if name == "C2":
            c2_scale = scale
        assert scale > 0, name
        np.testing.assert_allclose(
            jacobian[rows], numeric[rows], rtol=0, atol=2e-6 * scale, err_msg=name
        )
    if with_c:  # the unknown c enters C2 only
        c_column = jacobian[:, 16]
        assert np.all(c_column[: 8 * m + 1] == 0) and c_column[8 * m + 17] == 0
        assert np.abs(c_column[8 * m + 1 : 8 * m + 17]).max() > 0
        np.testing.assert_allclose(c_column, numeric[:, 16], rtol=0, atol=2e-6 * c2_scale)


def test_residuals_are_the_costs_of_eqs_13_15_16() -> None:
    recon = _reconstruction(_task(3), noise=None)
    w1, w2, c = 7.0, 11.0, -0.4
    problem = _problem(recon, w1=w1, w2=w2, with_c=True)
    x = _start(problem, np.random.default_rng(3), c=c, perturbation=0.03)
    residuals, _ = evaluate(x, problem, with_jacobian=False)
    H = x[:16].reshape(4, 4)
    m = len(problem.points)

    def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
        q = X @ P.T
        return q[:, :2] / q[:, 2:]

    forward = problem.points @ H.T
    backward = problem.goal_points @ np.linalg.inv(H).T
    expected_c1 = sum(
        np.sum((project(P, forward) - problem.goal_px[k]) ** 2)
        + np.sum((project(P, backward) - problem.initial_px[k]) ** 2)
        for k, P in enumerate(problem.cameras)
    )
    assert np.sum(residuals[: 8 * m] ** 2) == pytest.approx(expected_c1, rel=1e-10)
    Hn = H / np.linalg.det(H) ** 0.25
    eye = np.eye(4)
    p = (Hn - eye) @ (Hn - eye) @ (Hn @ Hn - 2 * c * Hn + eye)  # eq. 14 at H (eq. 15)
    assert np.sum(residuals[8 * m + 1 : 8 * m + 17] ** 2) == pytest.approx(
        w1 * np.sum(p**2), rel=1e-10
    )
    assert residuals[8 * m + 17] ** 2 == pytest.approx(w2 * np.linalg.det(Hn - eye) ** 2, rel=1e-8)


def test_euclidean_costs_vanish_at_a_true_displacement() -> None:
    """With exact data H is a displacement conjugate: p(H) = 0 with c = cos theta, and
    det(H - I) = 0, so C2 and C3 vanish and the start is already the solution."""
    task = _task(4)
    recon = _reconstruction(task, noise=None)
    problem = _problem(recon, w1=DEFAULT_W1, w2=DEFAULT_W2, with_c=True)
    H = estimate_motion_linear(problem.points, problem.goal_points)
    H = H / np.linalg.det(H) ** 0.25 * np.sign(np.trace(H))
    x = np.r_[H.ravel(), np.cos(task.angle)]
    residuals, _ = evaluate(x, problem, with_jacobian=False)
    m = len(problem.points)
    assert np.abs(residuals[: 8 * m]).max() < 1e-6  # pixels
    assert abs(residuals[8 * m]) < 1e-9  # gauge: det H = 1
    assert np.abs(residuals[8 * m + 1 :]).max() < 1e-6 * max(1.0, np.sqrt(DEFAULT_W2))


def test_singular_motion_raises() -> None:
    problem = _problem(_reconstruction(_task(0), noise=None), 1.0, 1.0, with_c=True)
    x = np.zeros(17)
    x[:16] = np.diag([1.0, 1.0, 1.0, 0.0]).ravel()
    with pytest.raises(DrakeIbvsError, match="singular"):
        evaluate(x, problem)


# --------------------------------------------------------------------------- refinement


@pytest.mark.parametrize("seed", [0, 1])
def test_noise_free_tasks_are_reproduced(seed: int) -> None:
    """Exact images: both methods give the ground-truth views within 1e-6 px (docs/design.md §2)."""
    task = _task(10 + seed)
    arguments = task.plan_arguments(views=6)
    truth = task.true_views(6, task.ground_truth_mode())
    for method in ("reprojection", "full"):
        result = plan_trajectory(**arguments, method=method)
        assert result.method == method
        error = np.abs(result.views - truth).max()
        assert error <= 1e-6, f"{method}: views off by {error:.3g} px"
        assert abs(result.rotation_angle - task.angle) <= 1e-6
        assert result.reprojection_rms_px <= 1e-5


def test_noise_free_task_with_extra_poses_is_reproduced() -> None:
    task = _task(12, num_extra_poses=3)
    truth = task.true_views(6, task.ground_truth_mode())
    for method in ("reprojection", "full"):
        result = plan_trajectory(**task.plan_arguments(views=6), method=method)
        assert np.abs(result.views - truth).max() <= 1e-6, method


def test_full_beats_linear_on_eigenvalue_deviation_under_noise() -> None:
    """±1 px + rounding, 20 fixed tasks: eq. 17 pulls H's eigenvalues towards
    {1, 1, e^(+-i theta)} (the paper's Table I). Tasks whose DLT has det H <= 0 (not a
    displacement; `full` refuses them) are left out of both."""
    linear, full = [], []
    for seed in range(20):
        task = _task(100 + seed)
        recon = _reconstruction(task, noise=1.0, seed=seed)
        H_linear = ESTIMATORS["linear"](recon).H
        if np.linalg.det(H_linear) <= 0:
            continue
        linear.append(_eigenvalue_deviation(H_linear, task.angle))
        full.append(_eigenvalue_deviation(ESTIMATORS["full"](recon).H, task.angle))
    assert len(full) >= 14
    # measured: median 0.83 (full) vs 3.8 (linear), full lower on 17 of the 18 tasks
    assert np.median(full) <= 0.6 * np.median(linear)
    assert np.mean(np.array(full) < np.array(linear)) >= 0.75


def test_reprojection_keeps_the_exact_dlt_of_five_points() -> None:
    """With 5 points the DLT maps the triangulated points exactly, which minimises eq. 13
    (each term is then the optimal-triangulation residual); with more points the refinement
    must lower eq. 13."""
    for num_points, expect_equal in ((5, True), (7, False)):
        recon = _reconstruction(_task(20, num_points=num_points), noise=1.0)
        linear = estimate_linear(recon)
        refined = estimate_reprojection(recon)
        problem = _problem(recon, 0.0, 0.0, with_c=False)
        T = _similarity(recon)

        def cost(H: np.ndarray, problem: MotionProblem = problem, T: np.ndarray = T) -> float:
            H = _unit_det(T @ H @ np.linalg.inv(T))
            r = evaluate(H.ravel(), problem, with_jacobian=False)[0]
            return float(np.sum(r[: 8 * len(problem.points)] ** 2))

        if expect_equal:
            assert cost(refined.H) == pytest.approx(cost(linear.H), rel=1e-6)
        else:
            assert cost(refined.H) < 0.8 * cost(linear.H)


def test_refinement_pulls_the_eigenvalues_onto_a_displacement() -> None:
    """Eq. 17 makes H (nearly) a displacement conjugate: eigenvalues {1, 1, e^(+-i phi)} for
    some phi, a frame-invariant property the noisy DLT lacks. The result has det H = 1 and
    tr H >= 0 (LM never crosses det H = 0)."""
    angles = np.linspace(0.0, np.pi, 361)
    before, after = [], []
    for seed in range(10):
        recon = _reconstruction(_task(200 + seed), noise=1.0, seed=seed)
        X, Y = recon.poses[0], recon.poses[1]
        H0 = estimate_motion_linear(X, Y)
        if np.linalg.det(H0) <= 0:
            continue
        H = refine_motion(
            X, Y, recon.cameras, recon.images[0], recon.images[1], DEFAULT_W1, DEFAULT_W2, True
        )
        assert np.linalg.det(H) == pytest.approx(1.0, rel=1e-9)
        assert np.trace(H) >= 0
        before.append(_eigenvalue_deviation(H0, angles))
        after.append(_eigenvalue_deviation(H, angles))
    assert len(after) >= 6
    # measured: median distance from the family 0.04 after vs 0.9 before, 8 of 8 lower
    assert np.median(after) < 0.3 * np.median(before)
    assert np.mean(np.array(after) < np.array(before)) >= 0.8


# --------------------------------------------------------------------------- bad input


def _mirrored(recon: Reconstruction) -> Reconstruction:
    """The goal points reflected (X* = S X, det S = -1): the DLT is not a displacement."""
    S = np.diag([1.0, 1.0, -1.0, 1.0])
    poses = recon.poses.copy()
    poses[1] = poses[0] @ S.T
    return replace(recon, poses=poses)


def test_start_with_negative_determinant_raises() -> None:
    recon = _mirrored(_reconstruction(_task(0), noise=None))
    assert np.linalg.det(estimate_motion_linear(recon.poses[0], recon.poses[1])) < 0
    for estimator in (estimate_full, estimate_reprojection, ESTIMATORS["full"]):
        with pytest.raises(DrakeIbvsError, match=r"not a displacement \(det H = .* <= 0") as info:
            estimator(recon)
        message = str(info.value)
        assert "linear estimate" in message and "method 'bundle'" in message


def test_noisy_task_whose_dlt_reverses_orientation_is_refused() -> None:
    """End to end: ±1 px noise gives this task's DLT det H < 0; `full` says so."""
    task = _task(101)
    measured = task.measure(1.0, np.random.default_rng([7, 1]), rounding=True)
    recon = _reconstruction(task, noise=1.0, seed=1)
    assert np.linalg.det(estimate_motion_linear(recon.poses[0], recon.poses[1])) < 0
    with pytest.raises(DrakeIbvsError, match="not a displacement"):
        plan_trajectory(**measured.plan_arguments(6, task.knot_index), method="full")


@pytest.mark.parametrize(
    ("w1", "w2"),
    [(-1.0, 1.0), (1.0, -0.5), (float("nan"), 1.0), (1.0, float("inf")), ("a", 1.0)],
)
def test_bad_weights_raise(w1: object, w2: object) -> None:
    recon = _reconstruction(_task(0), noise=None)
    with pytest.raises(DrakeIbvsError, match="weights w1, w2 of eq. 17"):
        make_full_estimator(w1, w2)  # type: ignore[arg-type]
    with pytest.raises(DrakeIbvsError, match="weights w1, w2 of eq. 17"):
        estimate_full(recon, w1, w2)  # type: ignore[arg-type]
    X, Y = recon.poses[0], recon.poses[1]
    images = recon.images
    with pytest.raises(DrakeIbvsError, match="weights w1, w2 of eq. 17"):
        refine_motion(X, Y, recon.cameras, images[0], images[1], w1, w2, True)  # type: ignore[arg-type]


def test_bad_weight_in_problem_and_bad_budget_raise() -> None:
    recon = _reconstruction(_task(0), noise=None)
    with pytest.raises(DrakeIbvsError, match="weight w1 of eq. 17"):
        _problem(recon, -1.0, 0.0, with_c=True)
    with pytest.raises(DrakeIbvsError, match="max_evaluations"):
        make_full_estimator(1.0, 1.0, max_evaluations=0)


def test_bad_shapes_raise() -> None:
    recon = _reconstruction(_task(0), noise=None)
    problem = _problem(recon, 1.0, 1.0, with_c=True)
    with pytest.raises(DrakeIbvsError, match=r"cameras must have shape \(2, 3, 4\)"):
        replace(problem, cameras=problem.cameras[:1])
    with pytest.raises(DrakeIbvsError, match=r"goal_px must have shape \(2, 5, 2\)"):
        replace(problem, goal_px=problem.goal_px[:, :4])
    with pytest.raises(DrakeIbvsError, match=r"\(4, 4\) matrix"):
        adjugate4(np.eye(3))


def test_make_full_estimator_uses_its_weights() -> None:
    recon = _reconstruction(_task(30), noise=1.0)
    assert np.linalg.det(estimate_motion_linear(recon.poses[0], recon.poses[1])) > 0
    default = make_full_estimator(DEFAULT_W1, DEFAULT_W2)(recon).H
    np.testing.assert_allclose(default, estimate_full(recon).H, rtol=0, atol=1e-12)
    other = make_full_estimator(0.0, 0.0)(recon).H
    assert np.abs(other - default).max() > 1e-6
    assert make_full_estimator(2.0, 3.0).__name__ == "estimate_full_w1_2_w2_3"
