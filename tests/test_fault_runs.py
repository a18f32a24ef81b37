"""Each fault type on one short closed-loop run of paper-case1 (planned + Broyden), and the
status a run ends in."""

import argparse
import json
import re

import numpy as np
import pytest

from drake_ibvs.cli import simulate as simulate_command
from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.diagram.simulate import simulate
from drake_ibvs.errors import DrakeIbvsError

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


def _joint_speeds(run) -> np.ndarray:
    """(K - 1, 6) mean joint speeds over each logged period from the servo start on (rad/s)."""
    times, q = run.logs.times, run.logs.q
    speeds = np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None]
    return speeds[times[1:] > run.logs.servo_start + 0.2]


def test_four_leds_gone_for_3_s_the_arm_waits_then_converges_and_says_so():
    run = _run([{"kind": "dropout", "start": START, "duration": 3.0, "count": 4}], 30.0)
    assert run.status == "converged", run.reason
    assert re.search(r"after waiting 3\.[01] s with the arm stopped", run.reason)
    assert run.final_joint_error_rad < 0.05
    waiting = (run.logs.times > START + 0.5) & (run.logs.times < START + 3.0)
    assert np.max(np.abs(np.diff(run.logs.q[waiting], axis=0))) < 1e-3


def test_a_goal_beyond_the_joint_limits_is_refused_before_the_run(capsys):
    goal = list(load_scenario("paper-case1").goal_q)
    goal[4] = 2.0  # joint 5 at 114.6 deg, past the PUMA's +-100
    with pytest.raises(DrakeIbvsError, match=r"joint 5 at 114\.6 deg \(limits \[-100, 100\] deg\)"):
        simulate("paper-case1", overrides={"goal_q": goal})
    parser = argparse.ArgumentParser()
    simulate_command.add_arguments(parser)
    args = parser.parse_args(["paper-case1", "--scenario-text", f"{{goal_q: {goal}}}"])
    assert simulate_command.run(args) == 2
    out, err = capsys.readouterr()
    assert out == "" and "cannot take the goal pose" in err and "Traceback" not in err
    goal[4], goal[5] = 0.8168, -0.5027 + 2.0 * np.pi  # joint 6 at 331 deg = -29 deg: allowed
    load_scenario("paper-case1").with_overrides({"goal_q": goal})


def test_a_goal_within_the_margin_the_servo_keeps_ends_held_at_the_joint_limit():
    # Joint 3's goal, 25.2 deg, lies 19.8 deg below its 45 deg limit: inside the arm's range
    # but not inside the 0.4 rad (22.9 deg) the servo keeps from it.
    controller = {"respect_joint_limits": True, "joint_limit_margin": 0.4}
    run = simulate("paper-case1", overrides={**BROYDEN, "controller": controller}, duration=14.0)
    assert run.status == "joint_limit", run.reason
    assert run.reason.startswith("joint 3 held at its limit from t = ")
    assert "within the 22.9 deg margin the servo keeps" in run.reason
    top = np.radians(45.0) - 0.4
    assert np.max(run.logs.q[:, 2]) < top + 0.01  # period-sampled saturation: a hair over
    assert run.final_image_error_px > 3.0 and not run.fov_exit


def _wrist_singular_goal() -> list[float]:
    goal = list(load_scenario("paper-case1").goal_q)
    goal[4] = 0.0  # q5 = 0: joints 4 and 6 turn about one axis
    return goal


def test_a_goal_at_the_wrist_singularity_is_reached_and_the_reason_says_why_joints_differ():
    run = simulate("paper-case1", overrides={**BROYDEN, "goal_q": _wrist_singular_goal()})
    assert run.status == "converged", run.reason
    assert run.details["final_tool_position_error_mm"] < 10.0
    assert run.details["goal_min_singular_value_px_per_rad"] < 0.1
    # joints 4 and 6 trade off: the goal image is matched with other joint angles
    assert run.final_joint_error_rad > 0.1
    assert "the goal is at a singular pose of the arm" in run.reason
    assert f"{run.final_joint_error_rad:.2f} rad from goal_q" in run.reason
    assert np.max(_joint_speeds(run)) < 1.0  # the servo stays as calm as the exploration


def test_the_exact_jacobian_at_the_wrist_singularity_stays_bounded_and_ends_singular():
    # J at the current q loses a direction at q5 = 0 (under 1 px/rad): the damped law turns
    # the +-3 px noise into a few rad/s on the wrist, the undamped one into tens.
    overrides = {"jacobian": "true", "goal_q": _wrist_singular_goal()}
    run = simulate("paper-case1", overrides=overrides, duration=15.0)
    assert run.status == "singular", run.reason
    assert "the goal is at a singular pose" in run.reason
    assert "the servo's Jacobian has been near singular since" in run.reason
    assert np.all(np.isfinite(run.logs.q)) and np.max(_joint_speeds(run)) < 5.0
    assert run.final_image_error_px < 3.0  # the image is matched; the joints are not settled
    undamped = {**overrides, "controller": {"damping": 0.0}}
    assert np.max(_joint_speeds(simulate("paper-case1", overrides=undamped, duration=15.0))) > 10


def test_a_stall_short_of_the_goal_after_a_dropout_is_explored_away(tmp_path, capsys):
    """paper-case2 after two LEDs drop out of the left image (noise seed 2): the arm stops
    short of the goal with a few px of error (the estimated J is wrong there). The stall
    test re-explores and the run converges, and says so; without it the arm is still short
    at 35 s."""
    parser = argparse.ArgumentParser()
    simulate_command.add_arguments(parser)
    summary_path = tmp_path / "summary.json"
    argv = ["paper-case2", "--jacobian", "broyden", "--drop-features", "2"]
    argv += ["--drop-camera", "left", "--seed", "2", "--duration", "35"]
    assert simulate_command.run(parser.parse_args([*argv, "--json", str(summary_path)])) == 0
    message = capsys.readouterr().err  # the run's one-line account
    assert re.search(r"converged: .*\(\d after a stall short of the goal\)", message), message
    summary = json.loads(summary_path.read_text())
    assert not summary["fov_exit"] and summary["final_joint_error_rad"] < 0.05
    overrides = {
        **BROYDEN,
        "features": {"seed": 2},
        "faults": [{"kind": "dropout", "count": 2, "duration": 1.0, "cameras": "left"}],
        "exploration": {"reexplore_stall_error_px": None},
    }
    without = simulate("paper-case2", overrides=overrides, duration=35.0)
    assert without.status == "timeout" and without.details["stall_reexplorations"] == 0
    assert without.final_joint_error_rad > 0.1 and without.final_image_error_px > 2.0
