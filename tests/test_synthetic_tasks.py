"""Tests of the synthetic ground truth (drake_ibvs.testing.synthetic_tasks)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.testing.synthetic_tasks import (
    TASK_KINDS,
    PlanningTask,
    coplanarity_heights,
    default_min_height_ratio,
    random_rig,
    random_rotation,
    random_task,
    rotation_matrix,
    turntable_task,
)

SEEDS = st.integers(min_value=0, max_value=2**32 - 1)


def _in_image(task: PlanningTask, uv: np.ndarray, margin: float = 10.0) -> bool:
    """All pixels of ``uv`` (..., 2) at least ``margin`` inside the image."""
    w, h = task.rig.width, task.rig.height
    return bool(
        np.all(uv[..., 0] >= margin)
        and np.all(uv[..., 0] <= w - margin)
        and np.all(uv[..., 1] >= margin)
        and np.all(uv[..., 1] <= h - margin)
    )


def test_rotation_matrix_is_a_rotation_about_the_axis() -> None:
    rng = np.random.default_rng(0)
    w = rng.normal(size=3)
    w /= np.linalg.norm(w)
    angles = np.linspace(-3, 3, 7)
    r = rotation_matrix(w, angles)
    assert r.shape == (7, 3, 3)
    np.testing.assert_allclose(
        r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-14
    )
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)
    np.testing.assert_allclose(r @ w, np.broadcast_to(w, (7, 3)), atol=1e-14)
    np.testing.assert_allclose(np.arccos((np.trace(r, axis1=1, axis2=2) - 1) / 2), np.abs(angles))
    q = random_rotation(rng)
    np.testing.assert_allclose(q @ q.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(q) == pytest.approx(1.0)


def test_rig_looks_at_the_work_volume() -> None:
    rig = random_rig(np.random.default_rng(1))
    centres = rig.centres
    assert 0.3 < np.linalg.norm(centres[0] - centres[1]) < 0.5
    assert np.all(np.abs(np.linalg.norm(centres, axis=1) - 1.0) < 0.1)
    centre_px = rig.project(rig.work_centre)
    np.testing.assert_allclose(centre_px, [[150, 150], [150, 150]], atol=20)
    # the whole work ball projects inside the image
    d = np.random.default_rng(2).normal(size=(2000, 3))
    ball = rig.work_radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    assert rig.visible(ball, margin=0.0)
    # pinhole camera matrices: the left 3x3 of K[R|t] is invertible, depth > 0 in front
    assert np.all(rig.depths(ball) > 0.5)


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, kind=st.sampled_from(TASK_KINDS), views=st.integers(1, 10))
def test_ground_truth_starts_at_initial_and_ends_at_goal(seed: int, kind: str, views: int) -> None:
    task = random_task(np.random.default_rng(seed), kind=kind, views=views)  # type: ignore[arg-type]
    for mode in ("knot", "screw"):
        tv = task.true_views(views, mode)  # type: ignore[arg-type]
        assert tv.shape == (views + 1, 2, task.num_points, 2)
        np.testing.assert_array_equal(tv[0], task.initial)
        np.testing.assert_array_equal(tv[-1], task.goal)
    kp = task.true_knot_points(views)
    assert kp.shape == (views + 1, 2, 2)
    np.testing.assert_array_equal(kp, task.true_views(views)[:, :, task.knot_index])


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, kind=st.sampled_from(TASK_KINDS), extra=st.integers(0, 4))
def test_everything_in_view_and_in_front(seed: int, kind: str, extra: int) -> None:
    task = random_task(
        np.random.default_rng(seed),
        kind=kind,
        num_extra_poses=extra,  # type: ignore[arg-type]
    )
    rig = task.rig
    pts = [task.true_points(6, "knot").reshape(-1, 3), task.calibration_points]
    pts.append(task.points_extra.reshape(-1, 3))
    if kind == "pure_rotation":
        pts.append(task.true_points(6, "screw").reshape(-1, 3))
    allp = np.vstack(pts)
    assert np.all(rig.depths(allp) > 0.1)
    assert _in_image(task, rig.project(allp))
    for img in (task.initial, task.goal, task.calibration, task.extra_poses):
        assert _in_image(task, img)
    assert task.calibration.shape == (2, 21, 2)
    assert task.extra_poses.shape == (extra, 2, task.num_points, 2)
    np.testing.assert_allclose(task.extra_poses, np.moveaxis(rig.project(task.points_extra), 0, 1))


@settings(max_examples=30, deadline=None)
@given(seed=SEEDS, num_points=st.integers(4, 10))
def test_gripper_points_not_coplanar(seed: int, num_points: int) -> None:
    task = random_task(np.random.default_rng(seed), num_points=num_points, gripper_size=0.08)
    h = coplanarity_heights(task.points_initial)
    assert h.min() >= default_min_height_ratio(num_points) * 0.08 - 1e-12
    if num_points <= 6:
        assert h.min() >= 0.1 * 0.08 - 1e-12

    # rigid motion: pairwise distances preserved at the goal, the extra poses and every view
    def dists(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(x[..., :, None, :] - x[..., None, :, :], axis=-1)

    d0 = dists(task.points_initial)
    np.testing.assert_allclose(dists(task.points_goal), d0, atol=1e-12)
    np.testing.assert_allclose(
        dists(task.true_points(6)), np.broadcast_to(d0, (7,) + d0.shape), atol=1e-12
    )


def test_coplanarity_heights_detects_planar_points() -> None:
    planar = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1]], float)
    h = coplanarity_heights(planar)
    assert h.shape == (5,)
    assert h.min() == pytest.approx(0.0)
    tetra = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    assert coplanarity_heights(tetra)[0] == pytest.approx(1 / np.sqrt(3))


@settings(max_examples=30, deadline=None)
@given(seed=SEEDS, noise=st.sampled_from([0.0, 0.5, 1.0, 2.0, 3.0]), extra=st.integers(0, 3))
def test_measurement_noise_is_bounded_and_integer(seed: int, noise: float, extra: int) -> None:
    task = random_task(np.random.default_rng(seed), num_extra_poses=extra)
    m = task.measure(noise, np.random.default_rng(seed + 1))
    pairs = [
        (m.initial, task.initial),
        (m.goal, task.goal),
        (m.calibration, task.calibration),
        (m.extra_poses, task.extra_poses),
    ]
    for meas, true in pairs:
        assert meas.shape == true.shape
        np.testing.assert_array_equal(meas, np.round(meas))
        assert np.all(np.abs(meas - true) <= noise + 0.5 + 1e-12)
    exact = task.measure(0.0, rounding=False)
    np.testing.assert_array_equal(exact.initial, task.initial)
    np.testing.assert_array_equal(exact.extra_poses, task.extra_poses)
    unrounded = task.measure(noise, np.random.default_rng(seed + 1), rounding=False)
    assert np.all(np.abs(unrounded.goal - task.goal) <= noise)


def test_noise_is_uniform_and_reaches_its_bound() -> None:
    task = random_task(np.random.default_rng(3), num_calibration=200)
    m = task.measure(3.0, np.random.default_rng(4), rounding=False)
    err = (m.calibration - task.calibration).ravel()
    assert err.min() > -3 and err.max() < 3
    assert err.min() < -2.8 and err.max() > 2.8
    assert abs(err.mean()) < 0.2
    assert np.std(err) == pytest.approx(3 / np.sqrt(3), rel=0.1)


def test_same_noise_on_common_images_with_fewer_extra_poses() -> None:
    task = random_task(np.random.default_rng(5), num_extra_poses=6)
    full = task.measure(2.0, np.random.default_rng(9))
    part = task.with_extra_poses(2).measure(2.0, np.random.default_rng(9))
    np.testing.assert_array_equal(full.initial, part.initial)
    np.testing.assert_array_equal(full.calibration, part.calibration)
    np.testing.assert_array_equal(full.extra_poses[:2], part.extra_poses)
    with pytest.raises(DrakeIbvsError):
        task.with_extra_poses(7)


@settings(max_examples=30, deadline=None)
@given(seed=SEEDS)
def test_general_kind_is_a_rigid_motion_with_the_stated_ranges(seed: int) -> None:
    task = random_task(np.random.default_rng(seed))
    r = task.rotation
    np.testing.assert_allclose(
        task.points_goal, task.points_initial @ r.T + task.translation, atol=1e-12
    )
    assert 40 <= np.rad2deg(task.true_rotation_angle) <= 170
    assert 0.3 - 1e-12 <= np.linalg.norm(task.knot_translation) <= 0.5 + 1e-12
    assert np.linalg.norm(task.axis) == pytest.approx(1.0)
    assert task.ground_truth_mode() == "knot"
    # the knot point moves on a straight line in equal steps
    g = task.true_points(6)[:, task.knot_index]
    np.testing.assert_allclose(
        np.diff(g, axis=0), np.broadcast_to(task.knot_translation / 6, (6, 3)), atol=1e-12
    )
    # equal rotation steps about w
    pts = task.true_points(6)
    rel = pts - g[:, None, :]
    step = rotation_matrix(task.axis, task.angle / 6)
    np.testing.assert_allclose(rel[1:], rel[:-1] @ step.T, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_defective_kind_has_a_large_pitch(seed: int) -> None:
    task = random_task(np.random.default_rng(seed), kind="defective")
    assert abs(task.pitch_translation) >= 0.5 * np.linalg.norm(task.knot_translation) - 1e-12
    assert task.angle > 0
    assert not task.is_pure_rotation


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS, with_extra=st.booleans())
def test_pure_rotation_kind_is_a_rotation_about_an_axis(seed: int, with_extra: bool) -> None:
    task = random_task(
        np.random.default_rng(seed), kind="pure_rotation", num_extra_poses=3 if with_extra else 0
    )
    assert task.is_pure_rotation
    assert task.pitch_translation == pytest.approx(0.0, abs=1e-12)
    # there is a fixed axis: the points c + s w do not move
    c = task.screw_axis_point
    line = c + np.outer([-1.0, 0.0, 2.0], task.axis)
    np.testing.assert_allclose(line @ task.rotation.T + task.translation, line, atol=1e-12)
    assert task.ground_truth_mode() == ("knot" if with_extra else "screw")
    # screw truth: every point stays at a fixed distance from the axis, equal angle steps
    pts = task.true_points(6, "screw")
    rel = pts - c
    radial = rel - (rel @ task.axis)[..., None] * task.axis
    np.testing.assert_allclose(
        np.linalg.norm(radial, axis=-1),
        np.broadcast_to(np.linalg.norm(radial[0], axis=-1), (7, task.num_points)),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        rel @ task.axis, np.broadcast_to(rel[0] @ task.axis, (7, task.num_points)), atol=1e-12
    )
    step = rotation_matrix(task.axis, task.angle / 6)
    np.testing.assert_allclose(rel[1:], rel[:-1] @ step.T, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_pure_translation_kind(seed: int) -> None:
    task = random_task(np.random.default_rng(seed), kind="pure_translation")
    assert task.true_rotation_angle == 0.0
    np.testing.assert_allclose(task.rotation, np.eye(3))
    np.testing.assert_allclose(
        task.points_goal - task.points_initial,
        np.broadcast_to(task.translation, (task.num_points, 3)),
        atol=1e-12,
    )
    s = np.arange(7)[:, None, None] / 6
    expected = task.points_initial + s * task.translation
    np.testing.assert_allclose(task.true_points(6), expected, atol=1e-12)
    np.testing.assert_allclose(task.true_points(6, "screw"), expected, atol=1e-12)


def test_screw_and_knot_truth_agree_when_the_knot_is_on_the_axis() -> None:
    task = random_task(np.random.default_rng(11), kind="general")
    # rebuild the same motion as a screw about an axis through the knot point
    g0 = task.points_initial[task.knot_index]
    t = g0 - task.rotation @ g0 + 0.2 * task.axis
    from dataclasses import replace

    on_axis = replace(task, translation=t, points_goal=task.points_initial @ task.rotation.T + t)
    np.testing.assert_allclose(
        on_axis.true_points(6, "knot"), on_axis.true_points(6, "screw"), atol=1e-12
    )


def test_calibration_sources_and_sizes() -> None:
    rng = np.random.default_rng(12)
    task = random_task(rng, num_calibration=0)
    assert task.calibration.shape == (2, 0, 2)
    assert task.plan_arguments()["calibration"] is None
    task = random_task(rng, num_calibration=26, calibration_source="gripper")
    assert task.calibration.shape == (2, 26, 2)
    assert _in_image(task, task.calibration)
    # paper-like: 21 + 2 * 5 = 31 points for F
    task = random_task(rng)
    assert task.calibration.shape[1] + 2 * task.num_points == 31


def test_plan_input_json_format() -> None:
    task = random_task(np.random.default_rng(13), num_extra_poses=2, knot_index=3)
    doc = task.to_plan_input(1.0, np.random.default_rng(1), views=5, method="full")
    doc = json.loads(json.dumps(doc))
    assert set(doc) == {
        "calibration",
        "initial",
        "goal",
        "extra_poses",
        "views",
        "knot_index",
        "method",
    }
    assert doc["views"] == 5 and doc["knot_index"] == 3 and doc["method"] == "full"
    assert len(doc["initial"]["left"]) == 5 and len(doc["goal"]["right"]) == 5
    assert len(doc["calibration"]["left"]) == 21
    assert len(doc["extra_poses"]) == 2 and set(doc["extra_poses"][0]) == {"left", "right"}
    assert all(isinstance(v, int) for uv in doc["initial"]["left"] for v in uv)
    exact = task.to_plan_input(rounding=False, method=None)
    assert "method" not in exact
    np.testing.assert_allclose(np.array(exact["initial"]["right"]), task.initial[1])
    args = task.plan_arguments()
    assert set(args) == {"initial", "goal", "calibration", "extra_poses", "views", "knot_index"}
    assert len(args["extra_poses"]) == 2


def test_tasks_are_reproducible() -> None:
    a = random_task(np.random.default_rng(7), num_extra_poses=2)
    b = random_task(np.random.default_rng(7), num_extra_poses=2)
    np.testing.assert_array_equal(a.initial, b.initial)
    np.testing.assert_array_equal(a.extra_poses, b.extra_poses)
    np.testing.assert_array_equal(a.rig.left, b.rig.left)


def test_bad_arguments_raise_the_project_error() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(DrakeIbvsError):
        random_task(rng, kind="spiral")  # type: ignore[arg-type]
    with pytest.raises(DrakeIbvsError):
        random_task(rng, knot_index=5)
    with pytest.raises(DrakeIbvsError):
        random_task(rng, rotation_deg=(10, 5))
    with pytest.raises(DrakeIbvsError):
        random_task(rng, translation_mm=(3000, 4000), max_tries=50)
    task = random_task(rng)
    with pytest.raises(DrakeIbvsError):
        task.measure(-1.0)
    with pytest.raises(DrakeIbvsError):
        task.measure(1.0, None)
    with pytest.raises(DrakeIbvsError):
        task.true_views(0)


def _rigid(camera: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K, world-to-camera R and centre of a (3, 4) camera K [R | -R c]."""
    K, R = scipy.linalg.rq(camera[:, :3])
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    return K / K[2, 2], R, -np.linalg.solve(camera[:, :3], camera[:, 3])


@settings(max_examples=20, deadline=None)
@given(seed=SEEDS, extra=st.sampled_from([0, 3]))
def test_turntable_is_a_critical_motion(seed: int, extra: int) -> None:
    task = turntable_task(np.random.default_rng(seed), num_extra_poses=extra)
    axis = np.array([0.0, 1.0, 0.0])
    assert task.kind == "turntable" and task.is_pure_rotation
    assert 10 <= task.num_points <= 40
    assert np.deg2rad(20) <= task.angle <= np.deg2rad(40)
    # the goal and every extra pose turn about the vertical axis through the work centre
    np.testing.assert_allclose(np.abs(task.axis), axis)
    np.testing.assert_allclose(task.points_initial @ task.rotation.T, task.points_goal, atol=1e-12)
    for pose in task.points_extra:
        turn = pose.T @ np.linalg.pinv(task.points_initial.T)
        np.testing.assert_allclose(turn @ axis, axis, atol=1e-9)
        np.testing.assert_allclose(turn @ turn.T, np.eye(3), atol=1e-9)
    # the rig: one camera (same K), the right one the left one turned about the same axis
    K_left, R_left, c_left = _rigid(task.rig.left)
    K_right, R_right, c_right = _rigid(task.rig.right)
    np.testing.assert_allclose(K_left, K_right, atol=1e-9)
    relative = R_right.T @ R_left  # world turn taking the left camera to the right one
    np.testing.assert_allclose(relative @ axis, axis, atol=1e-9)
    np.testing.assert_allclose(relative @ c_left, c_right, atol=1e-9)
    assert np.arccos(np.clip((np.trace(relative) - 1) / 2, -1, 1)) >= np.deg2rad(10) - 1e-9
    # everything in view, the truth starts at the initial and ends at the goal images
    views = task.true_views(6, task.ground_truth_mode())
    assert _in_image(task, views) and _in_image(task, task.calibration)
    np.testing.assert_allclose(views[0], task.initial, atol=1e-9)
    np.testing.assert_allclose(views[-1], task.goal, atol=1e-9)


def test_turntable_bad_arguments_raise_the_project_error() -> None:
    with pytest.raises(DrakeIbvsError, match="num_points"):
        turntable_task(np.random.default_rng(0), num_points=4)
    with pytest.raises(DrakeIbvsError, match="rotation_deg"):
        turntable_task(np.random.default_rng(0), rotation_deg=(30.0, 20.0))


def test_another_gripper_makes_the_same_motions() -> None:
    task = random_task(np.random.default_rng(5), num_extra_poses=2)
    same = task.with_gripper(task.points_initial)
    for name in ("initial", "goal", "extra_poses", "points_goal", "points_extra"):
        np.testing.assert_allclose(getattr(same, name), getattr(task, name), atol=1e-9)
    points = task.points_initial.mean(axis=0) + np.random.default_rng(6).uniform(
        -0.05, 0.05, (30, 3)
    )
    bigger = task.with_gripper(points)
    assert bigger.initial.shape == (2, 30, 2) and bigger.extra_poses.shape == (2, 2, 30, 2)
    # the moved gripper keeps its shape: the same distances in every pose
    for moved in (bigger.points_goal, *bigger.points_extra):
        np.testing.assert_allclose(
            np.linalg.norm(moved - moved[0], axis=1),
            np.linalg.norm(points - points[0], axis=1),
            atol=1e-12,
        )
    with pytest.raises(DrakeIbvsError, match=r"\(M, 3\)"):
        task.with_gripper(points[:4])
