"""The planner on wild and degenerate input: a plan or a DrakeIbvsError, never a traceback."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_ibvs.geometry import DrakeIbvsError, plan_trajectory
from drake_ibvs.testing.synthetic_tasks import random_task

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
