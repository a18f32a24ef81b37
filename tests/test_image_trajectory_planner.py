"""Tests of the ImageTrajectoryPlanner LeafSystem alone, with fixed feature inputs from
synthetic noise-free (and noisy) planning tasks, simulated across plan_time."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry import plan_trajectory
from drake_ibvs.systems.image_trajectory_planner import ImageTrajectoryPlanner
from drake_ibvs.testing.synthetic_tasks import random_task

M = 5
PERIOD = 0.1
PLAN_TIME = 1.0
EPS = 1e-9


@pytest.fixture(scope="module")
def task():
    return random_task(np.random.default_rng(11), num_points=M, num_extra_poses=3)


def make_planner(task, **kwargs) -> ImageTrajectoryPlanner:
    options = {"plan_time": PLAN_TIME, "method": "linear"}
    options.update(kwargs)
    return ImageTrajectoryPlanner(M, task.goal.reshape(-1), task.calibration, **options)


def start(planner: ImageTrajectoryPlanner, features: np.ndarray):
    context = planner.CreateDefaultContext()
    port = planner.GetInputPort("features")
    port.FixValue(context, features)
    return Simulator(planner, context), context, port


def outputs(planner: ImageTrajectoryPlanner, context, t: float) -> tuple[np.ndarray, np.ndarray]:
    """reference, reference_rate at time t, on a copy of the context (state unchanged)."""
    context = context.Clone()
    context.SetTime(t)
    return (
        planner.GetOutputPort("reference").Eval(context).copy(),
        planner.GetOutputPort("reference_rate").Eval(context).copy(),
    )


def test_ports_and_no_feedthrough(task) -> None:
    planner = make_planner(task)
    assert planner.GetInputPort("features").size() == 4 * M
    assert planner.GetOutputPort("reference").size() == 4 * M
    assert planner.GetOutputPort("reference_rate").size() == 4 * M
    assert not planner.HasAnyDirectFeedthrough()


def test_nan_before_plan_then_planned_trajectory(task) -> None:
    planner = make_planner(task)
    s0 = task.initial.reshape(-1)
    goal = task.goal.reshape(-1)
    simulator, context, _ = start(planner, s0)
    simulator.AdvanceTo(PLAN_TIME - PERIOD / 2)
    reference, rate = outputs(planner, context, context.get_time())
    assert np.all(np.isnan(reference)) and np.all(np.isnan(rate))
    assert planner.get_plan(context) is None and planner.get_duration(context) is None
    np.testing.assert_array_equal(planner.get_initial_features(context), s0)
    # constant features: every exploration view repeats s0 and is dropped
    assert planner.get_exploration_views(context).shape == (0, 2, M, 2)

    simulator.AdvanceTo(PLAN_TIME + EPS)
    plan = planner.get_plan(context)
    assert plan is not None and plan.method == "linear"
    t0 = planner.get_plan_start_time(context)
    assert t0 == pytest.approx(PLAN_TIME)
    duration = planner.get_duration(context)
    trajectory = planner.get_trajectory(context)
    assert duration == trajectory.duration >= 5.0
    end = t0 + duration

    reference, rate = outputs(planner, context, t0)
    np.testing.assert_array_equal(reference, s0)
    np.testing.assert_array_equal(rate, np.zeros(4 * M))
    reference, rate = outputs(planner, context, end)
    np.testing.assert_array_equal(reference, goal)
    np.testing.assert_array_equal(rate, np.zeros(4 * M))
    reference, _ = outputs(planner, context, end + 5.0)
    np.testing.assert_array_equal(reference, goal)

    # midway: the plan's virtual gripper at half the way (the correction is ~0 without noise)
    reference, _ = outputs(planner, context, t0 + duration / 2)
    np.testing.assert_allclose(
        reference, plan.synthesize(np.array([0.5]))[0].reshape(-1), atol=1e-6
    )
    d0, d1 = trajectory.endpoint_offsets
    assert np.max(np.abs(d0)) < 1e-6 and np.max(np.abs(d1)) < 1e-6
    # ... which is the ground truth (docs/design.md §2) for noise-free data
    truth = task.true_views(views=2)[1].reshape(-1)
    np.testing.assert_allclose(reference, truth, atol=1e-6)

    # the simulator keeps running past the end with the plan unchanged
    simulator.AdvanceTo(end + 0.5)
    np.testing.assert_array_equal(planner.get_plan(context).views, plan.views)


def test_reference_rate_matches_finite_difference(task) -> None:
    planner = make_planner(task)
    simulator, context, _ = start(planner, task.initial.reshape(-1))
    simulator.AdvanceTo(PLAN_TIME + EPS)
    t0 = planner.get_plan_start_time(context)
    duration = planner.get_duration(context)
    h = 1e-5
    for t in np.linspace(t0 - 0.3, t0 + duration + 0.3, 23):
        _, rate = outputs(planner, context, t)
        ahead, _ = outputs(planner, context, t + h)
        behind, _ = outputs(planner, context, t - h)
        np.testing.assert_allclose(rate, (ahead - behind) / (2 * h), atol=1e-4)
    # the peak feature speed follows the duration rule (nominal 40 px/s)
    assert planner.get_trajectory(context).peak_feature_speed() < 60.0


def feed_exploration(planner, task, plan_time: float):
    """t=0: NaN (latency); 0.1: s0; 0.2-0.4: extra poses; 0.5: s0 again; 0.6: a NaN view."""
    s0 = task.initial.reshape(-1)
    nan_view = task.extra_poses[0].reshape(-1).copy()
    nan_view[3] = np.nan
    sequence = [np.full(4 * M, np.nan), s0, *(v.reshape(-1) for v in task.extra_poses)]
    sequence += [s0, nan_view]
    simulator, context, port = start(planner, sequence[0])
    for k, features in enumerate(sequence):
        port.FixValue(context, features)
        simulator.AdvanceTo(k * PERIOD + PERIOD / 2)
    port.FixValue(context, s0)
    simulator.AdvanceTo(plan_time + EPS)
    return context


def test_exploration_views_become_extra_poses(task) -> None:
    plan_time = 0.8
    planner = make_planner(task, plan_time=plan_time)
    context = feed_exploration(planner, task, plan_time)
    np.testing.assert_array_equal(planner.get_initial_features(context), task.initial.reshape(-1))
    np.testing.assert_array_equal(planner.get_exploration_views(context), task.extra_poses)
    plan = planner.get_plan(context)
    expected = plan_trajectory(
        task.initial, task.goal, task.calibration, extra_poses=task.extra_poses, method="linear"
    )
    np.testing.assert_allclose(plan.views, expected.views, atol=1e-9)
    np.testing.assert_allclose(plan.views, task.true_views(), atol=1e-6)


def test_exploration_views_as_calibration(task) -> None:
    plan_time = 0.8
    planner = make_planner(task, plan_time=plan_time, exploration_views_as="calibration")
    context = feed_exploration(planner, task, plan_time)
    calibration = np.concatenate([task.calibration, *task.extra_poses], axis=1)
    expected = plan_trajectory(task.initial, task.goal, calibration, method="linear")
    np.testing.assert_allclose(planner.get_plan(context).views, expected.views, atol=1e-9)


def test_exploration_views_ignored_when_disabled(task) -> None:
    plan_time = 0.8
    planner = make_planner(task, plan_time=plan_time, use_exploration_views=False)
    context = feed_exploration(planner, task, plan_time)
    assert planner.get_exploration_views(context).shape == (0, 2, M, 2)
    expected = plan_trajectory(task.initial, task.goal, task.calibration, method="linear")
    np.testing.assert_allclose(planner.get_plan(context).views, expected.views, atol=1e-9)


def test_noisy_images_default_method_end_exactly_on_measured_images(task) -> None:
    measured = task.measure(noise_px=1.0, rng=np.random.default_rng(5))
    s0 = measured.initial.reshape(-1)
    goal = measured.goal.reshape(-1)
    planner = ImageTrajectoryPlanner(M, goal, measured.calibration, plan_time=0.3)
    simulator, context, _ = start(planner, s0)
    simulator.AdvanceTo(0.3 + EPS)
    t0 = planner.get_plan_start_time(context)
    end = t0 + planner.get_duration(context)
    np.testing.assert_array_equal(outputs(planner, context, t0)[0], s0)
    np.testing.assert_array_equal(outputs(planner, context, end)[0], goal)
    d0, d1 = planner.get_trajectory(context).endpoint_offsets
    assert np.max(np.abs(d0)) > 0.0 and np.max(np.abs(d1)) > 0.0  # the correction is active


def test_direct_mode_outputs_goal(task) -> None:
    planner = make_planner(task, reference="direct")
    goal = task.goal.reshape(-1)
    simulator, context, _ = start(planner, task.initial.reshape(-1))
    simulator.AdvanceTo(PLAN_TIME - PERIOD / 2)
    reference, rate = outputs(planner, context, context.get_time())
    assert np.all(np.isnan(reference)) and np.all(np.isnan(rate))
    simulator.AdvanceTo(PLAN_TIME + 2.0)
    assert planner.get_plan(context) is None
    assert planner.get_plan_start_time(context) == pytest.approx(PLAN_TIME)
    for t in (PLAN_TIME + 0.5, PLAN_TIME + 2.0):
        reference, rate = outputs(planner, context, t)
        np.testing.assert_array_equal(reference, goal)
        np.testing.assert_array_equal(rate, np.zeros(4 * M))


def test_plan_at_time_zero_waits_for_first_complete_sample(task) -> None:
    planner = make_planner(task, plan_time=0.0)
    simulator, context, port = start(planner, np.full(4 * M, np.nan))
    simulator.AdvanceTo(PERIOD / 2)
    assert planner.get_plan(context) is None
    port.FixValue(context, task.initial.reshape(-1))
    simulator.AdvanceTo(PERIOD + EPS)
    assert planner.get_plan_start_time(context) == pytest.approx(PERIOD)
    np.testing.assert_array_equal(outputs(planner, context, PERIOD)[0], task.initial.reshape(-1))


def test_planning_failure_stops_the_simulation(task) -> None:
    initial = task.initial.copy()
    initial[:, 1] = initial[:, 0]  # two gripper points on the same pixel in both images
    planner = make_planner(task)
    simulator, _, _ = start(planner, initial.reshape(-1))
    with pytest.raises(DrakeIbvsError, match="ImageTrajectoryPlanner: planning at t = 1.000 s"):
        simulator.AdvanceTo(PLAN_TIME + 0.5)


def test_never_complete_initial_image_is_an_error(task) -> None:
    features = task.initial.reshape(-1).copy()
    features[0] = np.nan
    planner = make_planner(task)
    simulator, _, _ = start(planner, features)
    with pytest.raises(DrakeIbvsError, match="no complete stereo image"):
        simulator.AdvanceTo(PLAN_TIME + 0.5)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"plan_time": -1.0},
        {"period": 0.0},
        {"reference": "straight"},
        {"exploration_views_as": "both"},
        {"views": 0},
        {"knot_index": M},
        {"method": "nonsense"},
        {"peak_feature_speed": 0.0},
        {"min_duration": -1.0},
        {"duration": 0.0},
        {"num_samples": 1},
    ],
)
def test_constructor_validation(task, kwargs) -> None:
    with pytest.raises(DrakeIbvsError):
        make_planner(task, **kwargs)


def test_goal_validation(task) -> None:
    with pytest.raises(DrakeIbvsError):
        ImageTrajectoryPlanner(M, np.zeros(4 * M - 1), None, plan_time=1.0)
    with pytest.raises(DrakeIbvsError):
        ImageTrajectoryPlanner(M, np.full(4 * M, np.nan), None, plan_time=1.0)


def test_views_beyond_max_extra_poses_serve_f_only(task) -> None:
    """With max_extra_poses = 2 the two most distinct views are extra poses, the third F's."""
    from drake_ibvs.systems.image_trajectory_planner import _most_distinct

    plan_time = 0.8
    planner = make_planner(task, plan_time=plan_time, max_extra_poses=2)
    context = feed_exploration(planner, task, plan_time)
    views = list(task.extra_poses)
    keep = _most_distinct(task.initial, views, 2)
    rest = [views[i] for i in range(len(views)) if i not in keep]
    expected = plan_trajectory(
        task.initial,
        task.goal,
        np.concatenate([task.calibration, *rest], axis=1),
        extra_poses=[views[i] for i in keep],
        method="linear",
    )
    np.testing.assert_allclose(planner.get_plan(context).views, expected.views, atol=1e-9)
    np.testing.assert_allclose(planner.get_plan(context).views, task.true_views(), atol=1e-6)


def test_most_distinct_views_are_chosen_farthest_first() -> None:
    from drake_ibvs.systems.image_trajectory_planner import _most_distinct

    initial = np.zeros((2, M, 2))
    views = [initial + offset for offset in (1.0, 10.0, 10.5, 5.0, -9.0)]
    # 10.5 is farthest from s_0; then -9 (9 from s_0, its nearest); then 5 (5 from s_0)
    assert _most_distinct(initial, views, 3) == [2, 3, 4]
    assert _most_distinct(initial, views, None) == [0, 1, 2, 3, 4]
    with pytest.raises(DrakeIbvsError, match="max_extra_poses"):
        ImageTrajectoryPlanner(M, np.zeros(4 * M), None, plan_time=1.0, max_extra_poses=0)


def test_hold_stands_the_reference_still_and_resumes_where_it_stood(task) -> None:
    planner = make_planner(task)
    simulator, context, _ = start(planner, task.initial.reshape(-1))
    hold = planner.GetInputPort("hold")
    hold.FixValue(context, [0.0])
    simulator.AdvanceTo(PLAN_TIME + 1.0 + EPS)  # planned at PLAN_TIME, 1 s along
    trajectory = planner.get_trajectory(context)
    held_at = context.get_time() - PLAN_TIME
    hold.FixValue(context, [1.0])
    simulator.AdvanceTo(context.get_time() + 2 * PERIOD)  # sampled: held from the next update
    t_hold = planner.get_trajectory_time(context)
    assert t_hold == pytest.approx(trajectory.t0 + held_at + PERIOD)
    for t in (context.get_time(), context.get_time() + 0.05):
        reference, rate = outputs(planner, context, t)
        np.testing.assert_array_equal(reference, trajectory.value(t_hold))
        np.testing.assert_array_equal(rate, np.zeros(4 * M))
    simulator.AdvanceTo(context.get_time() + 1.0)  # still held
    assert planner.get_trajectory_time(context) == t_hold
    hold.FixValue(context, [0.0])
    simulator.AdvanceTo(context.get_time() + PERIOD)  # released at this update
    released = context.get_time()
    for dt in (0.0, 0.37):  # resumes from t_hold: late by the time held
        reference, rate = outputs(planner, context, released + dt)
        np.testing.assert_allclose(reference, trajectory.value(t_hold + dt), atol=1e-12)
        np.testing.assert_allclose(rate, trajectory.rate(t_hold + dt), atol=1e-12)
