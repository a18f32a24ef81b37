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
        (_flags(limit=1.0), {}, "joint_limit", "joint limit from t = 5.0 s"),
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
