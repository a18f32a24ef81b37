"""Each fault type on one short closed-loop run of paper-case1 (planned + Broyden), and the
status a run ends in."""

import numpy as np
import pytest

from drake_ibvs.diagram.simulate import simulate

BROYDEN = {"jacobian": "broyden"}
#: paper-case1 plans at t = 1.3 s; the faults start once the servo runs.
START = 3.0


def _run(faults: list[dict], duration: float):
    return simulate("paper-case1", overrides={**BROYDEN, "faults": faults}, duration=duration)


def test_a_dropout_hides_the_leds_the_servo_sees_and_the_run_goes_on():
    run = _run([{"kind": "dropout", "start": START, "duration": 1.0, "leds": [1, 3]}], 6.0)
    logs = run.logs
    during = (logs.times > START + 0.15) & (logs.times < START + 0.95)
    after = logs.times > START + 1.25
    left_u = logs.features[:, 0:10:2]  # u of the five LEDs in the left image
    assert np.all(np.isnan(left_u[during][:, [1, 3]]))
    assert np.all(np.isfinite(left_u[during][:, [0, 2, 4]]))
    assert np.all(np.isfinite(logs.features[after]))
    assert run.status == "timeout" and not run.fov_exit  # cut short, still in view


def test_four_leds_gone_stop_the_arm_and_the_run_says_why():
    run = _run([{"kind": "dropout", "start": START, "duration": 3.0, "count": 4}], 4.5)
    assert run.status == "lost_features"
    assert "fewer than the minimum of LEDs" in run.reason and "t = 3.2 s" in run.reason
    q = run.logs.q
    resting = run.logs.times > START + 0.5
    assert np.max(np.abs(np.diff(q[resting], axis=0))) < 1e-3  # the arm stands still


def test_lost_frames_hold_then_stop():
    run = _run([{"kind": "frame_drop", "start": START, "duration": 2.0}], 4.5)
    assert run.status == "lost_features" and "no new camera frame" in run.reason


@pytest.mark.parametrize(
    "fault",
    [
        {"kind": "outlier", "start": START, "duration": 0.5, "leds": [2], "offset_px": 40.0},
        {"kind": "noise_burst", "start": START, "duration": 0.5, "amplitude_px": 10.0},
        {"kind": "estimator_reset", "start": 5.0},
    ],
    ids=lambda fault: fault["kind"],
)
def test_the_loop_recovers_from_a_short_fault(fault):
    run = _run([fault], 30.0)
    assert run.status == "converged", run.reason
    assert run.final_joint_error_rad < 0.05


def test_no_image_to_plan_from_is_a_status_not_a_traceback():
    run = _run([{"kind": "dropout", "start": 0.0, "duration": 2.0, "count": 1}], 3.0)
    assert run.status == "plan_failed" and "no complete stereo image" in run.reason


def test_a_goal_at_the_wrist_singularity_is_reached_and_the_reason_says_how():
    from drake_ibvs.diagram.scenario import load_scenario

    case1 = load_scenario("paper-case1")
    goal = list(case1.goal_q)
    goal[4] = 0.0  # q5 = 0: joints 4 and 6 turn about one axis
    run = simulate(case1.with_overrides({**BROYDEN, "goal_q": goal}))
    assert run.status == "converged"
    assert run.details["final_tool_position_error_mm"] < 10.0
    # joints 4 and 6 trade off: the goal image is matched with other joint angles
    assert run.final_joint_error_rad > 0.1 and "other joint angles" in run.reason
