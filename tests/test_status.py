"""How a run ends (drake_ibvs.diagram.status.classify), one case per status."""

import pytest

from drake_ibvs.diagram.status import STATUSES, ServoFlags, classify
from drake_ibvs.systems.ibvs_controller import WAITING_FOR_FRAMES, WAITING_FOR_POINTS


def _flags(waiting=0, limit=0.0, singular=0.0, errors=(40.0, 20.0, 10.0, 8.0)) -> ServoFlags:
    flags = ServoFlags()
    for k, error in enumerate(errors):
        last = k == len(errors) - 1
        flags.record(2.0 + k, waiting if last else 0, limit if last else 0, singular, error)
    return flags


def _classify(flags, **changes):
    arguments = dict(
        converged=False, fov_exit=False, fov_exit_time=None, respect_image_bounds=True,
        sim_time=5.0, servo_start=2.0, flags=flags,
    )  # fmt: skip
    arguments.update(changes)
    return classify(**arguments)


@pytest.mark.parametrize(
    "flags, changes, status, words",
    [
        (_flags(), {"converged": True}, "converged", "converged in view at t = 5.0 s"),
        (_flags(), {"fov_exit": True, "fov_exit_time": 3.2}, "fov_exit", "t = 3.2 s"),
        (_flags(), {"plan_error": "no complete image"}, "plan_failed", "no complete image"),
        (_flags(waiting=WAITING_FOR_POINTS), {}, "lost_features", "fewer than the minimum"),
        (_flags(waiting=WAITING_FOR_FRAMES), {}, "lost_features", "no new camera frame"),
        (_flags(limit=1.0), {}, "joint_limit", "held at its limit from t = 5.0 s"),
        (_flags(singular=1.0), {}, "singular", "near singular since t = 2.0 s"),
        (_flags(errors=(10.0, 15.0, 30.0)), {}, "diverged", "grew from 10.0 px"),
        (_flags(), {}, "timeout", "8.0 px RMS"),
        (_flags(), {"servo_start": None}, "timeout", "servo had not started"),
    ],
)
def test_each_status_with_its_reason(flags, changes, status, words):
    result = _classify(flags, **changes)
    assert result.status == status and status in STATUSES
    assert words in result.reason


def test_ignored_image_bounds_do_not_end_the_run_as_fov_exit():
    result = _classify(_flags(), fov_exit=True, fov_exit_time=3.0, respect_image_bounds=False)
    assert result.status == "timeout"


def test_a_run_that_converges_only_with_the_image_bounds_ignored_says_so():
    result = _classify(
        _flags(), converged=True, fov_exit=True, fov_exit_time=1.6, respect_image_bounds=False
    )
    assert result.status == "converged" and "in view" not in result.reason
    assert "image bounds ignored" in result.reason and "t = 1.6 s" in result.reason


def test_a_run_that_converges_at_a_singularity_says_so():
    result = _classify(_flags(singular=1.0), converged=True)
    assert result.status == "converged" and "near-singular" in result.reason


def test_a_run_that_converges_with_other_joint_angles_says_so():
    result = _classify(_flags(), converged=True, joint_error_rad=0.94)
    assert result.status == "converged" and "0.94 rad from goal_q" in result.reason
    assert "goal_q" not in _classify(_flags(), converged=True, joint_error_rad=0.01).reason


def test_a_joint_limit_reason_names_the_joints_held_and_the_task_note():
    flags = ServoFlags()
    for k, joints in enumerate([(0, 0, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0), (0, 0, 1, 0, 1, 0)]):
        flags.record(2.0 + k, 0, 1.0 if any(joints) else 0.0, 0.0, 9.0, joints)
    result = _classify(flags, joint_limit_note="goal_q puts joint 3 near its limit")
    assert result.status == "joint_limit"
    assert result.reason.startswith("joint 3, 5 held at its limit from t = 3.0 s")
    assert result.reason.endswith("; goal_q puts joint 3 near its limit")


def test_a_goal_at_a_singular_pose_is_converged_when_reached_else_singular():
    reached = _classify(_flags(), converged=True, goal_singular_value=0.01, joint_error_rad=0.9)
    assert reached.status == "converged"
    assert "singular pose of the arm" in reached.reason and "0.90 rad from goal_q" in reached.reason
    assert "servo's Jacobian" not in reached.reason
    both = _classify(_flags(singular=1.0), converged=True, goal_singular_value=0.01)
    assert "servo's Jacobian is near singular there too" in both.reason
    missed = _classify(_flags(singular=1.0), goal_singular_value=0.01)
    assert missed.status == "singular" and "not settled" in missed.reason
    assert "servo's Jacobian has been near singular since t = 2.0 s" in missed.reason


def test_a_converged_run_says_how_long_the_arm_waited():
    flags = ServoFlags()
    for k in range(10):
        flags.record(2.0 + 0.1 * k, WAITING_FOR_POINTS if 3 <= k < 7 else 0, 0, 0, 5.0)
    result = _classify(flags, converged=True)
    assert "after waiting 0.4 s with the arm stopped" in result.reason
    assert "waiting" not in _classify(_flags(), converged=True).reason


def test_a_run_stuck_at_a_singular_pose_away_from_the_goal_is_singular():
    result = _classify(_flags(), final_singular_value=0.4)
    assert result.status == "singular"
    assert "the arm ends at a singular pose, away from the goal's" in result.reason
    assert _classify(_flags(), converged=True, final_singular_value=0.4).status == "converged"
