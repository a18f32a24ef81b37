"""The planner on wild and degenerate input: a plan or a DrakeIbvsError, never a traceback."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_ibvs.geometry import DrakeIbvsError, plan_trajectory
from drake_ibvs.geometry.planner import MAX_MOTION_POINTS, _spread_subset
from drake_ibvs.testing.synthetic_tasks import PlanningTask, random_task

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


def _kabsch(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion (R, t) with b ~ a R^T + t of `(M, 3)` point sets."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    R = vt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))]) @ u.T
    return R, cb - R @ ca


def with_gripper(task: PlanningTask, points: np.ndarray) -> PlanningTask:
    """`task` with the `(M, 3)` world `points` as its gripper, moved as the old one is."""
    goal = points @ task.rotation.T + task.translation
    extra = np.zeros((len(task.points_extra), len(points), 3))
    for k, old in enumerate(task.points_extra):
        R, t = _kabsch(task.points_initial, old)
        extra[k] = points @ R.T + t
    rig = task.rig
    return replace(
        task,
        points_initial=points,
        points_goal=goal,
        points_extra=extra,
        initial=rig.project(points),
        goal=rig.project(goal),
        extra_poses=np.moveaxis(rig.project(extra), 0, 1) if len(extra) else extra[:, :0],
    )


def test_many_gripper_points_plan_every_point_from_a_spread_subset() -> None:
    base = random_task(np.random.default_rng(4))
    rng = np.random.default_rng(4)
    points = base.points_initial.mean(axis=0) + rng.uniform(-0.05, 0.05, size=(40, 3))
    points[:5] = base.points_initial
    task = with_gripper(base, points)
    subset = _spread_subset(np.stack([task.initial, task.goal]), 3, MAX_MOTION_POINTS)
    assert len(set(subset)) == MAX_MOTION_POINTS and 3 in subset
    assert np.all(np.diff(subset) > 0)
    result = plan_trajectory(**task.plan_arguments())
    assert result.views.shape == (7, 2, 40, 2)
    np.testing.assert_allclose(result.views, task.true_views(6), atol=1e-6)
