"""Property tests: noise-free, the planner reproduces the synthetic ground truth exactly.

Tasks come from :mod:`drake_ibvs.testing.synthetic_tasks` (random rigid motions, rotation 0-170 deg
about any axis, translation up to 500 mm, non-coplanar gripper points, random uncalibrated
cameras). Noise-free images without rounding must give the ground-truth views within 1e-6 px
and the rotation angle within 1e-6 rad for every estimator (docs/design.md §2, "The ground
truth the planner must reproduce"). A pure rotation without extra poses does not fix the plane
at infinity (docs/design.md §6, "A pure rotation"): the planner warns and follows the screw, so
the views are compared with the screw ground truth (every point on its arc about the true
axis).
"""

from __future__ import annotations

from itertools import permutations
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from drake_ibvs.geometry import ESTIMATORS, DrakeIbvsError, PlanResult, plan_trajectory
from drake_ibvs.testing.synthetic_tasks import PlanningTask, random_task

METHODS = ("linear", "reprojection", "full", "bundle")
PX_TOL = 1e-6
RAD_TOL = 1e-6
EIG_TOL = 1e-5  # eigenvalue 1 splits to 1 +/- 1e-7 even noise-free (docs/design.md §6)
SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SEEDS = st.integers(min_value=0, max_value=2**32 - 1)


def _require(method: str) -> None:
    if method not in ESTIMATORS:
        pytest.fail(f"planner has no estimator {method!r} (has {sorted(ESTIMATORS)})")


def _plan(task: PlanningTask, method: str, views: int = 6) -> PlanResult:
    """Plan from the exact (noise-free, unrounded) images of ``task``."""
    return plan_trajectory(**task.plan_arguments(views=views), method=method)


def _describe(task: PlanningTask) -> str:
    return str(task.summary())


def _pure_rotation_warned(result: PlanResult) -> bool:
    text = " ".join(result.warnings).lower()
    return "pure rotation" in text and "plane at infinity" in text


def _check_exact(task: PlanningTask, result: PlanResult, views: int, method: str) -> None:
    """Views, knot points, angle and eigenvalues of ``result`` against the ground truth."""
    m = task.num_points
    mode = task.ground_truth_mode()
    truth = task.true_views(views, mode)
    info = _describe(task)
    assert result.views.shape == (views + 1, 2, m, 2), info
    assert result.knot_points.shape == (views + 1, 2, 2), info
    assert result.method == method
    err = np.abs(result.views - truth).max()
    assert err <= PX_TOL, f"views off by {err:.3g} px ({mode} truth) for {info}"
    np.testing.assert_allclose(result.views[0], task.initial, atol=PX_TOL, rtol=0, err_msg=info)
    np.testing.assert_allclose(result.views[-1], task.goal, atol=PX_TOL, rtol=0, err_msg=info)
    np.testing.assert_allclose(
        result.knot_points, truth[:, :, task.knot_index], atol=PX_TOL, rtol=0, err_msg=info
    )
    dtheta = abs(result.rotation_angle - task.true_rotation_angle)
    assert dtheta <= RAD_TOL, f"theta off by {dtheta:.3g} rad for {info}"
    ideal = np.array([1, 1, np.exp(1j * task.angle), np.exp(-1j * task.angle)])
    eig = np.asarray(result.eigenvalues)
    assert eig.shape == (4,)
    # optimal matching of the two multisets (4! assignments)
    dev = min(np.abs(eig[list(p)] - ideal).max() for p in permutations(range(4)))
    assert dev <= EIG_TOL, f"eigenvalues {eig} vs ideal {ideal} for {info}"
    assert result.F.shape == (3, 3) and result.H.shape == (4, 4)
    assert np.isfinite(result.reprojection_rms_px) and result.reprojection_rms_px <= 1e-5
    if mode == "knot":
        assert not _pure_rotation_warned(result), f"{result.warnings} for {info}"


@st.composite
def task_specs(draw: Any, kind: str = "general", max_extra: int = 3) -> dict[str, Any]:
    """Arguments of :func:`_build`: a seed, the motion size, points, knot, extra poses, views.

    A plain dict, so that hypothesis reports a falsifying example as a reproducible recipe.
    """
    num_points = draw(st.integers(5, 8))
    theta = 0.0 if kind == "pure_translation" else draw(st.floats(0.5, 170.0))
    low_t = {"pure_translation": 1.0, "defective": 10.0}.get(kind, 0.0)
    high_t = 500.0
    if kind == "pure_rotation":
        # keep the rotation axis within ~0.4 m of the knot point, so that the screw arcs stay
        # in view: |t| = 2 r sin(theta / 2)
        high_t = min(500.0, 800.0 * np.sin(np.deg2rad(theta) / 2))
    return {
        "seed": draw(SEEDS),
        "kind": kind,
        "num_points": num_points,
        "knot_index": draw(st.integers(0, num_points - 1)),
        "views": draw(st.integers(1, 10)),
        "rotation_deg": theta,
        "translation_mm": draw(st.floats(low_t, high_t)),
        "num_extra_poses": draw(st.integers(0, max_extra)),
    }


def _build(spec: dict[str, Any]) -> PlanningTask:
    """The task of a :func:`task_specs` recipe (rejected if it cannot be kept in view)."""
    try:
        return random_task(
            np.random.default_rng(spec["seed"]),
            num_points=spec["num_points"],
            rotation_deg=(spec["rotation_deg"], spec["rotation_deg"]),
            translation_mm=(spec["translation_mm"], spec["translation_mm"]),
            num_extra_poses=spec["num_extra_poses"],
            kind=spec["kind"],
            knot_index=spec["knot_index"],
            views=spec["views"],
            max_tries=300,
        )
    except DrakeIbvsError:
        assume(False)
        raise


def _seeded_task(seed: int, **kwargs: Any) -> PlanningTask:
    return random_task(np.random.default_rng(seed), **kwargs)


# --------------------------------------------------------------------------- general


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(spec=task_specs("general"))
def test_noise_free_general_motion_is_exact(method: str, spec: dict[str, Any]) -> None:
    _require(method)
    task, views = _build(spec), spec["views"]
    # Below ~1 mm of translation along the axis two poses do not fix the plane at infinity
    # in floating point: such a motion is, numerically, a pure rotation (tested below).
    assume(abs(task.summary()["axial_translation_mm"]) >= 1.0)
    _check_exact(task, _plan(task, method, views), views, method)


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(spec=task_specs("defective"))
def test_noise_free_defective_screw_is_exact(method: str, spec: dict[str, Any]) -> None:
    """Translation along the axis: eigenvalue 1 has one eigenvector (docs/design.md §2, eq. 5)."""
    _require(method)
    task, views = _build(spec), spec["views"]
    assert abs(task.pitch_translation) > 0 or np.linalg.norm(task.knot_translation) == 0
    _check_exact(task, _plan(task, method, views), views, method)


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(spec=task_specs("pure_translation"))
# 1 mm: the linear estimate's sigma_2 (H - I) was 5e-10 of sigma_1, taken for a rotation.
@example(
    spec={
        "seed": 0,
        "kind": "pure_translation",
        "num_points": 5,
        "knot_index": 0,
        "views": 1,
        "rotation_deg": 0.0,
        "translation_mm": 1.0,
        "num_extra_poses": 1,
    }
)
def test_noise_free_pure_translation_is_exact(method: str, spec: dict[str, Any]) -> None:
    _require(method)
    task, views = _build(spec), spec["views"]
    result = _plan(task, method, views)
    _check_exact(task, result, views, method)
    assert abs(result.rotation_angle) <= RAD_TOL


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(spec=task_specs("pure_rotation", max_extra=0))
def test_pure_rotation_without_extra_poses_follows_the_screw(
    method: str, spec: dict[str, Any]
) -> None:
    """The plane at infinity is not fixed: warn, fall back to the screw, still exact."""
    _require(method)
    task, views = _build(spec), spec["views"]
    assert task.is_pure_rotation and task.ground_truth_mode() == "screw"
    result = _plan(task, method, views)
    assert _pure_rotation_warned(result), f"no pure-rotation warning: {result.warnings}"
    _check_exact(task, result, views, method)


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=SEEDS, extra=st.integers(2, 6), knot=st.integers(0, 4))
def test_pure_rotation_with_extra_poses_plans_the_straight_path(
    method: str, seed: int, extra: int, knot: int
) -> None:
    """Extra poses fix the plane at infinity: the knot point moves on the straight line."""
    _require(method)
    task = _seeded_task(seed, kind="pure_rotation", num_extra_poses=extra, knot_index=knot)
    assert task.ground_truth_mode() == "knot"
    _check_exact(task, _plan(task, method), 6, method)


@pytest.mark.parametrize("method", METHODS)
def test_noise_free_screw_of_tiny_pitch_is_a_screw_not_a_pure_rotation(method: str) -> None:
    """A general motion whose pitch is 0.19 mm over 136 deg still fixes the plane at infinity
    exactly: it must plan the straight path, not fall back to the pure rotation's screw."""
    _require(method)
    task = random_task(np.random.default_rng([0, 659]))
    assert 1e-4 < abs(task.pitch_translation) < 2e-4 and np.degrees(task.angle) > 130
    _check_exact(task, _plan(task, method), 6, method)


@pytest.mark.parametrize("method", METHODS)
@settings(max_examples=6, deadline=None)
@given(seed=SEEDS, kind=st.sampled_from(["general", "defective", "pure_translation"]))
def test_six_extra_poses_keep_it_exact(method: str, seed: int, kind: str) -> None:
    _require(method)
    task = _seeded_task(seed, kind=kind, num_extra_poses=6)
    _check_exact(task, _plan(task, method), 6, method)


@pytest.mark.parametrize("method", METHODS)
def test_paper_like_task_without_calibration_points(method: str) -> None:
    """F from the 2M = 10 gripper points alone (>= 8) is still exact noise-free."""
    _require(method)
    task = _seeded_task(2024, num_calibration=0)
    _check_exact(task, _plan(task, method), 6, method)


# --------------------------------------------------------------------------- end points


@pytest.mark.parametrize("method", METHODS)
@settings(max_examples=6, deadline=None)
@given(seed=SEEDS)
def test_end_views_stay_near_the_measured_images_under_noise(method: str, seed: int) -> None:
    """With 1 px noise and rounding, view 0 stays within a few px of the measured image.

    (View n is the initial gripper moved by the estimated motion, so its distance from the
    goal image measures the estimate: that is the benchmark's job.)
    """
    _require(method)
    task = _seeded_task(seed)
    measured = task.measure(1.0, np.random.default_rng(seed))
    try:
        result = plan_trajectory(**measured.plan_arguments(6, task.knot_index), method=method)
    except DrakeIbvsError:
        return  # refusing noisy input is allowed; accuracy is the benchmark's job
    if any("well above" in warning for warning in result.warnings):
        return  # the planner says its fit is poor: an honest answer
    assert np.abs(result.views[0] - measured.initial).max() <= 5.0


def test_default_method_is_bundle() -> None:
    task = _seeded_task(5)
    result = plan_trajectory(**task.plan_arguments())
    assert result.method == "bundle"


def test_too_few_points_raise_the_project_error() -> None:
    task = _seeded_task(6)
    args = task.plan_arguments()
    args["initial"] = args["initial"][:, :4]
    args["goal"] = args["goal"][:, :4]
    with pytest.raises(DrakeIbvsError):
        plan_trajectory(**args)
