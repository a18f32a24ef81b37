"""paper-occlusion closed loop with rendered features: the gripper really hides an LED from the
right camera mid-run, the extractor says so, and the servo goes on with the LEDs it sees."""

import numpy as np
import pytest

from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.diagram.simulate import simulate
from drake_ibvs.station.cameras import rig_cameras
from drake_ibvs.station.robot import led_positions_from_q
from drake_ibvs.vision.pinhole import CameraRig

#: Right LED 4: point 5 + 4 of the (2M,) points, left then right.
HIDDEN = 9


@pytest.fixture(scope="module")
def run():
    return simulate("paper-occlusion", overrides={"jacobian": "broyden"})


@pytest.fixture(scope="module")
def inside(run):
    """(K, 2M) whether each LED centre projects 5 px inside its image at each logged q."""
    scenario = load_scenario("paper-occlusion")
    rig = CameraRig(list(rig_cameras(scenario.robot, scenario.cameras)))
    return np.stack(
        [rig.in_image(rig.project(led_positions_from_q(q))[0], 5.0).ravel() for q in run.logs.q]
    )


def test_the_scenario_uses_rendered_features():
    assert load_scenario("paper-occlusion").features.source == "rendered"


def test_the_gripper_hides_an_led_that_is_inside_the_image(run, inside):
    imaged = run.logs.times > 0.05  # the log's t = 0 row precedes the first image
    times, inside = run.logs.times[imaged], inside[imaged]
    seen = np.isfinite(run.logs.features[imaged, ::2])  # (K, 2M)
    hidden = inside & ~seen
    hidden_times = times[hidden[:, HIDDEN]]
    assert hidden_times.size >= 20  # 2 s or more of camera samples
    assert 3.5 < hidden_times.min() < hidden_times.max() < 8.5  # mid-plan, not at an end
    during = (times > 4.6) & (times < 7.2)
    assert np.all(hidden[during, HIDDEN])
    # Nothing else is ever missing, nor anything at the exploration poses or at the end.
    others = np.delete(np.arange(seen.shape[1]), HIDDEN)
    assert np.all(seen[:, others]) and np.all(inside)
    exploring = times < run.logs.servo_start
    assert np.all(seen[exploring]) and np.all(seen[-1])


def test_the_servo_goes_on_with_four_leds_and_converges(run):
    times, q = run.logs.times, run.logs.q
    during = (times > 4.6) & (times < 7.2)
    assert np.abs(q[during][-1] - q[during][0]).max() > 0.1  # the arm did not stop and wait
    assert run.status == "converged", run.reason
    assert "waiting" not in run.reason
    assert not run.fov_exit
    assert run.final_joint_error_rad < 0.02
