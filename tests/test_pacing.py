"""Tests of the reference's pace: the pure rule and clock, and the planner paced by the
tracking error of the points it sees (ImageTrajectoryPlanner alone, fixed inputs)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_ibvs.analysis.metrics import image_error_rms
from drake_ibvs.control.pacing import ReferenceClock, TrackingPace
from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.image_trajectory_planner import ImageTrajectoryPlanner
from drake_ibvs.testing.synthetic_tasks import random_task

M = 5
PERIOD = 0.1
PLAN_TIME = 1.0
EPS = 1e-9


def test_the_rate_falls_linearly_from_start_to_stop_and_holds_at_the_minimum() -> None:
    pace = TrackingPace(5.0, 12.0, min_rate=0.1)
    assert pace.rate(0.0) == pace.rate(5.0) == 1.0
    assert pace.rate(8.5) == pytest.approx(0.55)
    assert pace.rate(12.0) == pytest.approx(0.1) and pace.rate(1e6) == pytest.approx(0.1)
    assert pace.rate(math.nan) == 1.0  # nothing seen: nothing to judge by


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ((0.0, 12.0), "start_px must be > 0"),
        ((5.0, 5.0), "stop_px must be > start_px"),
        ((5.0, 12.0, 1.0), r"min_rate must lie in \[0, 1\)"),
        ((5.0, 12.0, 0.1, "sometimes"), "when must be one of"),
    ],
)
def test_a_bad_pace_is_a_clear_error(arguments, message) -> None:
    with pytest.raises(DrakeIbvsError, match=message):
        TrackingPace(*arguments)


def test_the_clock_is_continuous_across_a_change_of_rate() -> None:
    clock = ReferenceClock(1.0, 1.0)
    assert clock.at(3.0) == 3.0
    slow = clock.with_rate(3.0, 0.25)
    assert slow.at(3.0) == 3.0 and slow.at(5.0) == pytest.approx(3.5)
    assert slow.with_rate(4.0, 0.25) is slow


def test_the_tracking_error_counts_the_coordinates_seen_only() -> None:
    reference = np.zeros(4)
    assert image_error_rms(np.array([3.0, 4.0, np.nan, np.nan]), reference) == pytest.approx(
        math.sqrt(12.5)
    )
    assert math.isnan(image_error_rms(np.full(4, np.nan), reference))


@pytest.fixture(scope="module")
def task():
    return random_task(np.random.default_rng(11), num_points=M, num_extra_poses=3)


def paced_planner(task, when: str) -> tuple[ImageTrajectoryPlanner, Simulator, object]:
    planner = ImageTrajectoryPlanner(
        M,
        task.goal.reshape(-1),
        task.calibration,
        plan_time=PLAN_TIME,
        method="linear",
        pace=TrackingPace(5.0, 12.0, min_rate=0.1, when=when),
    )
    context = planner.CreateDefaultContext()
    planner.GetInputPort("features").FixValue(context, task.initial.reshape(-1))
    simulator = Simulator(planner, context)
    simulator.AdvanceTo(PLAN_TIME + EPS)  # planned from the initial image
    assert planner.get_trajectory(context) is not None
    return planner, simulator, context


def run_for(simulator, context, seconds: float) -> float:
    """Advance by ``seconds``; the planner's trajectory time gained meanwhile (s)."""
    planner = simulator.get_system()
    before = planner.get_trajectory_time(context)
    simulator.AdvanceTo(context.get_time() + seconds)
    return planner.get_trajectory_time(context) - before


def behind(planner, context, pixels: float, hidden: int = 0) -> np.ndarray:
    """Features ``pixels`` px RMS off the reference now, which the next update compares them
    with (the features show the arm one period before), the first ``hidden`` points unseen
    in both images."""
    trajectory = planner.get_trajectory(context)
    shown = trajectory.value(planner.get_trajectory_time(context)).reshape(2, M, 2)
    s = shown + pixels
    s[:, :hidden] = np.nan
    return s.reshape(-1)


def test_an_unseen_point_far_behind_slows_the_reference_until_the_arm_catches_up(task) -> None:
    planner, simulator, context = paced_planner(task, "faults")
    features = planner.GetInputPort("features")
    features.FixValue(context, behind(planner, context, 0.0))
    assert run_for(simulator, context, 0.5) == pytest.approx(0.5)  # on track: as timed

    # Two points hidden, the others 20 px behind: the slowest pace (0.1).
    features.FixValue(context, behind(planner, context, 20.0, hidden=2))
    simulator.AdvanceTo(context.get_time() + PERIOD)
    assert planner.get_memory(context).rate == pytest.approx(0.1)
    rate = planner.GetOutputPort("reference_rate").Eval(context)
    tau = planner.get_trajectory_time(context)
    np.testing.assert_allclose(rate, 0.1 * planner.get_trajectory(context).rate(tau))

    # Every point back in view but still 8.5 px behind: the fault's pacing goes on.
    features.FixValue(context, behind(planner, context, 8.5))
    simulator.AdvanceTo(context.get_time() + PERIOD)
    assert planner.get_memory(context).rate == pytest.approx(0.55)
    # Caught up: as timed again, and no more pacing for an error without a fault.
    features.FixValue(context, behind(planner, context, 0.0))
    simulator.AdvanceTo(context.get_time() + PERIOD)
    assert planner.get_memory(context).rate == 1.0
    features.FixValue(context, behind(planner, context, 20.0))
    assert run_for(simulator, context, 0.3) == pytest.approx(0.3)


def test_paced_always_a_seen_error_slows_the_reference_without_a_fault(task) -> None:
    planner, simulator, context = paced_planner(task, "always")
    features = planner.GetInputPort("features")
    features.FixValue(context, behind(planner, context, 20.0))
    simulator.AdvanceTo(context.get_time() + PERIOD)
    assert run_for(simulator, context, 1.0) == pytest.approx(0.1)


def test_a_stale_frame_keeps_the_rate_and_starts_the_pacing(task) -> None:
    planner, simulator, context = paced_planner(task, "faults")
    features, fresh = planner.GetInputPort("features"), planner.GetInputPort("fresh")
    fresh.FixValue(context, [0.0])
    features.FixValue(context, behind(planner, context, 30.0))  # an old frame: not judged
    assert run_for(simulator, context, 0.3) == pytest.approx(0.3)
    assert planner.get_memory(context).pacing
    fresh.FixValue(context, [1.0])  # the first new frame shows the arm 30 px behind
    simulator.AdvanceTo(context.get_time() + PERIOD)
    assert planner.get_memory(context).rate == pytest.approx(0.1)


def test_the_scenario_pace_settings_are_checked() -> None:
    scenario = load_scenario("paper-case1")
    pace = scenario.planner.tracking_pace()
    assert pace is not None and pace.when == "faults"
    for overrides, message in (
        ({"planner": {"pace_tracking_error_px": [5.0]}}, "must be \\[start, stop\\]"),
        ({"planner": {"pace_tracking_error_px": [12.0, 5.0]}}, "stop_px must be > start_px"),
        ({"planner": {"pace_when": "never"}}, "planner.pace_when must be one of"),
    ):
        with pytest.raises(DrakeIbvsError, match=message):
            scenario.with_overrides(overrides).validate()
    assert scenario.with_overrides(
        {"planner": {"pace_tracking_error_px": None}}
    ).planner.tracking_pace() is None
