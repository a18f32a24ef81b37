"""The planner on wild and degenerate input: a plan or a DrakeIbvsError, never a traceback."""

from __future__ import annotations

import json
from dataclasses import replace
from functools import cache

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_ibvs.cli import main
from drake_ibvs.geometry import DrakeIbvsError, plan_trajectory
from drake_ibvs.geometry.degeneracy import HALF_TURN_WARN_DEG, check_half_turn
from drake_ibvs.geometry.planner import MAX_MOTION_POINTS, _spread_subset
from drake_ibvs.testing.synthetic_tasks import PlanningTask, StereoRig, random_task

WILD_VALUES = [np.nan, np.inf, -np.inf, 0.0, 1e300, -1e300, 1e-300, 1e12, -1e12]


@cache
def _arguments(seed: int) -> dict:
    task = random_task(np.random.default_rng(seed))
    return task.plan_arguments(1.0, np.random.default_rng(seed))


def _plan_or_error(arguments: dict) -> None:
    """Plan: finite views of the right shape, or a DrakeIbvsError (any other raise fails)."""
    try:
        result = plan_trajectory(**arguments)
    except DrakeIbvsError as error:
        assert str(error)
        return
    views = arguments.get("views", 6)
    assert result.views.shape == (views + 1, *arguments["initial"].shape)
    assert np.all(np.isfinite(result.views))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2),
    shift=st.tuples(
        st.sampled_from([0.0, 1e3, -1e4, 1e5, 1e9, -1e15]),
        st.sampled_from([0.0, -1e3, 1e5, 1e12]),
    ),
    scale_exponent=st.integers(-9, 9),
    duplicate=st.booleans(),
    wild=st.one_of(st.none(), st.tuples(st.sampled_from(WILD_VALUES), st.integers(0, 1000))),
)
def test_any_numeric_input_plans_or_raises_a_clear_error(
    seed: int,
    shift: tuple[float, float],
    scale_exponent: int,
    duplicate: bool,
    wild: tuple[float, int] | None,
) -> None:
    arguments = dict(_arguments(seed))
    for key in ("initial", "goal", "calibration"):
        arguments[key] = arguments[key] * 10.0**scale_exponent + np.array(shift)
    if duplicate:
        arguments["goal"] = arguments["goal"].copy()
        arguments["goal"][:, 1] = arguments["goal"][:, 0]
    if wild is not None:
        value, index = wild
        key = ("initial", "goal", "calibration")[index % 3]
        arguments[key] = arguments[key].copy()
        arguments[key].reshape(-1)[index % arguments[key].size] = value
    _plan_or_error(arguments)


@pytest.mark.parametrize("shift", [(1e5, 0.0), (3e3, -2e4), (-1e8, 1e8)])
def test_pixels_far_from_the_origin_plan_as_well_as_near_it(shift) -> None:
    """A shift of every pixel is a change of image origin: the plan shifts with it."""
    task = random_task(np.random.default_rng(1))
    arguments = task.plan_arguments(1.0, np.random.default_rng(1))
    truth = task.true_views(6)
    near = plan_trajectory(**arguments)
    for key in ("initial", "goal", "calibration"):
        arguments[key] = arguments[key] + np.array(shift)
    far = plan_trajectory(**arguments)
    near_error = np.linalg.norm(near.views - truth, axis=-1).mean()
    far_error = np.linalg.norm(far.views - np.array(shift) - truth, axis=-1).mean()
    assert far_error < max(1.5 * near_error, 1.0)
    near_angle_error = abs(near.rotation_angle - task.true_rotation_angle)
    assert abs(far.rotation_angle - task.true_rotation_angle) < near_angle_error + 0.02
    assert far.epipolar_rms_px == pytest.approx(near.epipolar_rms_px, rel=1e-3)
    # F and H are those of the given pixels: F's epipolar constraint holds on them.
    x = np.column_stack([arguments["initial"][0], np.ones(5)])
    x2 = np.column_stack([arguments["initial"][1], np.ones(5)])
    lines = x @ far.F.T
    distances = np.abs(np.sum(x2 * lines, axis=1)) / np.hypot(lines[:, 0], lines[:, 1])
    assert distances.max() < 5.0


def test_coordinates_beyond_any_image_are_refused() -> None:
    arguments = dict(_arguments(0))
    arguments["goal"] = arguments["goal"] + 1e12
    with pytest.raises(DrakeIbvsError, match="beyond 1e"):
        plan_trajectory(**arguments)


def test_many_gripper_points_plan_every_point_from_a_spread_subset() -> None:
    base = random_task(np.random.default_rng(4))
    rng = np.random.default_rng(4)
    count = MAX_MOTION_POINTS + 20
    points = base.points_initial.mean(axis=0) + rng.uniform(-0.05, 0.05, size=(count, 3))
    points[:5] = base.points_initial
    task = base.with_gripper(points)
    subset = _spread_subset(np.stack([task.initial, task.goal]), 3, MAX_MOTION_POINTS)
    assert len(set(subset)) == MAX_MOTION_POINTS and 3 in subset
    assert np.all(np.diff(subset) > 0)
    result = plan_trajectory(**task.plan_arguments())
    assert result.views.shape == (7, 2, count, 2)
    np.testing.assert_allclose(result.views, task.true_views(6), atol=1e-6)


def _flattened(task: PlanningTask, height: float, seed: int) -> PlanningTask:
    """`task` with its gripper projected onto its best plane, then moved off it by up to
    `height` (m) per point."""
    points = task.points_initial
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre)[2][2]
    offsets = np.random.default_rng(seed).uniform(-height, height, len(points))
    flat = points - np.outer((points - centre) @ normal, normal) + np.outer(offsets, normal)
    return task.with_gripper(flat)


def _cli_status(tmp_path, capsys, document: dict) -> tuple[int, dict | None, str]:
    path = tmp_path / "input.json"
    path.write_text(json.dumps(document))
    output = tmp_path / "plan.json"
    status = main(["plan", str(path), "-o", str(output)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, json.loads(output.read_text()) if status == 0 else None, err


def test_planar_gripper_in_two_poses_is_refused_saying_why_and_what_to_do(
    tmp_path, capsys
) -> None:
    task = _flattened(random_task(np.random.default_rng(10)), 0.0, 10)
    arguments = task.plan_arguments(0.5, np.random.default_rng(10))
    with pytest.raises(DrakeIbvsError) as error:
        plan_trajectory(**arguments)
    message = str(error.value)
    assert "coplanar" in message and " px" in message
    assert "do not fix the 4x4 projective motion" in message and "extra_poses" in message
    document = task.to_plan_input(0.5, np.random.default_rng(10), rounding=False)
    status, _, err = _cli_status(tmp_path, capsys, document)
    assert status == 2 and "coplanar" in err


def test_nearly_planar_gripper_in_two_poses_gets_a_warning(tmp_path, capsys) -> None:
    task = _flattened(random_task(np.random.default_rng(7)), 0.002, 7)
    arguments = task.plan_arguments(1.0, np.random.default_rng(7))
    result = plan_trajectory(**arguments)
    assert any("nearly coplanar" in warning for warning in result.warnings)
    document = task.to_plan_input(1.0, np.random.default_rng(7), rounding=False)
    status, plan, err = _cli_status(tmp_path, capsys, document)
    assert status == 0 and any("nearly coplanar" in w for w in plan["warnings"])
    assert "warning: the gripper points are nearly coplanar" in err


def test_planar_gripper_with_extra_poses_plans_and_with_one_gets_a_warning() -> None:
    task = _flattened(random_task(np.random.default_rng(1), num_extra_poses=8), 0.0, 1)
    result = plan_trajectory(**task.plan_arguments(0.3, np.random.default_rng(1)))
    assert not any("coplanar" in warning for warning in result.warnings)
    assert np.linalg.norm(result.views - task.true_views(6), axis=-1).mean() < 5.0
    one = task.with_extra_poses(1).plan_arguments(0.3, np.random.default_rng(1))
    one = plan_trajectory(**one)
    assert any("only 1 extra pose" in warning for warning in one.warnings)


def test_goal_within_noise_of_the_initial_view_is_refused(tmp_path, capsys) -> None:
    task = random_task(np.random.default_rng(3))
    task = replace(task, points_goal=task.points_initial, goal=task.initial)
    arguments = task.plan_arguments(3.0, np.random.default_rng(3))
    with pytest.raises(DrakeIbvsError, match="no significant motion"):
        plan_trajectory(**arguments)
    document = task.to_plan_input(3.0, np.random.default_rng(3))
    status, _, err = _cli_status(tmp_path, capsys, document)
    assert status == 2 and "no significant motion" in err


def test_fundamental_matrix_from_one_plane_is_refused(tmp_path, capsys) -> None:
    """Every correspondence related by one homography: F is not determined."""
    rng = np.random.default_rng(5)
    homography = np.array([[1.05, 0.02, -30.0], [-0.01, 0.98, 4.0], [1e-4, -5e-5, 1.0]])

    def stereo(left: np.ndarray) -> np.ndarray:
        right = cv2.perspectiveTransform(left[None], homography)[0]
        return np.stack([left, right]) + rng.uniform(-0.5, 0.5, size=(2, *left.shape))

    initial = stereo(rng.uniform(100, 200, size=(6, 2)))
    goal = stereo(rng.uniform(100, 200, size=(6, 2)))
    calibration = stereo(rng.uniform(10, 290, size=(30, 2)))
    with pytest.raises(DrakeIbvsError, match="fundamental matrix is not determined"):
        plan_trajectory(initial, goal, calibration=calibration)
    document = {
        name: {"left": value[0].tolist(), "right": value[1].tolist()}
        for name, value in (("initial", initial), ("goal", goal), ("calibration", calibration))
    }
    status, _, err = _cli_status(tmp_path, capsys, document)
    assert status == 2 and "fundamental matrix is not determined" in err


def _forward_rig() -> StereoRig:
    """The right camera 0.3 m ahead of the left on (nearly) the same optical axis."""
    K = np.array([[400.0, 0.0, 150.0], [0.0, 400.0, 150.0], [0.0, 0.0, 1.0]])
    cameras = [
        K @ np.hstack([np.eye(3), -np.array([[x], [0.0], [z]])])
        for x, z in ((0.0, -1.4), (0.003, -1.1))
    ]
    return StereoRig(cameras[0], cameras[1], work_radius=0.25)


def test_epipole_inside_the_gripper_image_gets_a_warning(tmp_path, capsys) -> None:
    rng = np.random.default_rng(6)
    task = random_task(rng, rig=_forward_rig(), translation_mm=(40.0, 80.0), num_calibration=40)
    # put the gripper around the optical axis, where the epipoles are
    task = task.with_gripper(2.0 * (task.points_initial - task.points_initial.mean(axis=0)))
    result = plan_trajectory(**task.plan_arguments(0.05, np.random.default_rng(6)))
    assert any("epipole" in warning for warning in result.warnings)
    document = task.to_plan_input(0.05, np.random.default_rng(6), rounding=False)
    status, plan, err = _cli_status(tmp_path, capsys, document)
    assert status == 0 and any("epipole" in w for w in plan["warnings"])
    assert "warning: the left epipole" in err or "warning: the right epipole" in err


def test_half_turns_are_refused_and_near_half_turns_warned(tmp_path, capsys) -> None:
    exact = random_task(np.random.default_rng([7, 0]), rotation_deg=(180.0, 180.0))
    with pytest.raises(DrakeIbvsError, match="half turn"):
        plan_trajectory(**exact.plan_arguments())
    status, _, err = _cli_status(tmp_path, capsys, exact.to_plan_input(rounding=False))
    assert status == 2 and "half turn" in err
    near = random_task(np.random.default_rng([7, 1]), rotation_deg=(168.0, 168.0))
    result = plan_trajectory(**near.plan_arguments(1.0, np.random.default_rng(1)))
    assert any("near a half turn" in warning for warning in result.warnings)
    # exact images of a general screw just short of a half turn: the plan is exact
    short = random_task(np.random.default_rng([7, 2]), rotation_deg=(179.5, 179.5))
    plan = plan_trajectory(**short.plan_arguments())
    np.testing.assert_allclose(plan.views, short.true_views(6), atol=1e-6)


def test_the_half_turn_check_uses_the_angles_interval() -> None:
    """A turn whose interval theta + 2.6 sd reaches 180 deg is warned at any estimate; the
    fixed thresholds hold without a standard deviation; exact images are not warned."""
    warning = check_half_turn(np.deg2rad(150.0), "general", 0.5, np.deg2rad(15.0))
    assert len(warning) == 1 and "near a half turn" in warning[0] and "+- 15.0" in warning[0]
    assert check_half_turn(np.deg2rad(150.0), "general", 0.5, np.deg2rad(2.0)) == []
    assert check_half_turn(np.deg2rad(150.0), "general", 0.5) == []
    assert check_half_turn(np.deg2rad(150.0), "general", 0.0, np.deg2rad(15.0)) == []
    assert check_half_turn(np.deg2rad(165.0), "general", 0.5, np.deg2rad(1.0))
    with pytest.raises(DrakeIbvsError, match="half turn"):
        check_half_turn(np.deg2rad(178.0), "general", 0.5, np.deg2rad(1.0))


def test_exact_images_near_a_half_turn_plan_only_from_an_exact_fit() -> None:
    """Exact images of a general screw at 179 deg: an exact fit is planned, an inexact one
    (a half turn, where the fit ends as the rounding takes it) is refused."""
    theta = np.deg2rad(179.0)
    assert check_half_turn(theta, "general", 0.0, float("nan"), 1e-9) == []
    assert check_half_turn(theta, "general", 0.0) == []  # no fit to judge: as before
    with pytest.raises(DrakeIbvsError, match="half turn"):
        check_half_turn(theta, "general", 0.0, float("nan"), 0.01)


def test_a_half_turn_estimated_well_short_of_it_is_warned(tmp_path, capsys) -> None:
    """A half turn at +-3 px estimated at 154 deg, below the fixed warning threshold: its
    interval reaches 180 deg, so the plan says the sense of the turn is not fixed."""
    task = random_task(np.random.default_rng([7, 5]), rotation_deg=(180.0, 180.0))
    plan = plan_trajectory(**task.plan_arguments(3.0, np.random.default_rng([8, 5])))
    assert np.rad2deg(plan.rotation_angle) < HALF_TURN_WARN_DEG
    assert any("near a half turn" in warning for warning in plan.warnings)
    document = task.to_plan_input(3.0, np.random.default_rng([8, 5]), rounding=False)
    status, result, err = _cli_status(tmp_path, capsys, document)
    assert status == 0 and any("near a half turn" in w for w in result["warnings"])
    assert "warning: the gripper turns by" in err


def test_a_half_turn_is_planned_one_way_round_or_refused() -> None:
    """At exactly 180 deg the turn about the axis a and about -a is one motion, seen in the
    same pixels, and both ways round are straight-path plans that differ in between: a plan
    is right when it is close to one of them."""
    for index in range(6):
        task = random_task(np.random.default_rng([7, index]), rotation_deg=(180.0, 180.0))
        reverse = replace(task, axis=-task.axis)
        senses = [task.true_views(6), reverse.true_views(6)]
        np.testing.assert_allclose(senses[0][-1], senses[1][-1], atol=1e-9)
        assert np.linalg.norm(senses[0][3] - senses[1][3], axis=-1).mean() > 1.0
        arguments = task.plan_arguments(1.0, np.random.default_rng([8, index]))
        try:
            plan = plan_trajectory(**arguments)
        except DrakeIbvsError as error:
            assert "half turn" in str(error)
            continue
        assert any("near a half turn" in warning for warning in plan.warnings)
        errors = [np.linalg.norm(plan.views - truth, axis=-1).mean() for truth in senses]
        assert min(errors) < 10.0


def test_the_angle_test_is_left_out_where_two_poses_do_not_fix_the_angle() -> None:
    """A nearly planar gripper in two poses: no pixel-only angle to test the priors' against;
    a solid one, or the same gripper with extra poses, has one."""
    from drake_ibvs.geometry.bundle_estimator import angle_identified
    from drake_ibvs.geometry.reconstruction import reconstruct

    def reconstruction(task: PlanningTask, extra: int = 0):
        arguments = task.plan_arguments(1.0, np.random.default_rng(7))
        poses = [arguments["initial"], arguments["goal"], *arguments["extra_poses"][:extra]]
        return reconstruct(np.stack(poses), arguments["calibration"])

    solid = random_task(np.random.default_rng(7), num_extra_poses=2)
    assert angle_identified(reconstruction(solid))
    flat = _flattened(solid, 0.002, 7)
    assert not angle_identified(reconstruction(flat))
    assert angle_identified(reconstruction(flat, extra=2))
