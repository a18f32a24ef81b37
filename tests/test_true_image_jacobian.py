"""TrueImageJacobian (the ground-truth baseline) against finite differences of the projection."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station import robot as R
from drake_ibvs.station.cameras import DEFAULT_RIGS
from drake_ibvs.systems.true_image_jacobian import TrueImageJacobian
from drake_ibvs.vision.pinhole import PinholeCamera

CASE1_INITIAL = np.array([-0.3770, 0.9424, -0.8168, 0.1026, 1.9478, 0.6284])
CASE1_GOAL = np.array([-0.3770, 0.0628, 0.4398, 0.7540, 0.8168, -0.5027])


@pytest.fixture(scope="module")
def parts():
    """(plant, robot, cameras) of the default rig."""
    plant = MultibodyPlant(0.0)
    robot = R.add_robot(plant)
    plant.Finalize()
    cams = [
        PinholeCamera.from_pose(c.width, c.height, c.focal_length_px, c.xyz, c.rpy)
        for c in DEFAULT_RIGS["puma560"]
    ]
    return plant, robot, cams


@pytest.fixture(scope="module")
def system(parts):
    plant, robot, cams = parts
    return TrueImageJacobian(plant, robot.arm, robot.led_frames, *cams), cams


def project(cams, q):
    """s (4M,) of the LEDs at q through the cameras, from the pure-numpy DH model."""
    p = R.led_positions_from_q(q)
    return np.concatenate([cam.project(p)[0].reshape(-1) for cam in cams])


@pytest.mark.parametrize("q", [CASE1_INITIAL, CASE1_GOAL, CASE1_INITIAL + 0.2])
def test_matches_central_differences_of_the_projection(system, q):
    sys, cams = system
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("joint_positions").FixValue(ctx, q)
    J = np.asarray(sys.GetOutputPort("jacobian").Eval(ctx)).reshape(20, 6)
    h = 1e-6
    J_fd = np.column_stack(
        [(project(cams, q + h * e) - project(cams, q - h * e)) / (2 * h) for e in np.eye(6)]
    )
    assert np.abs(J).max() > 50.0  # px/rad: a real image Jacobian, not zeros
    np.testing.assert_allclose(J, J_fd, atol=1e-4 * np.abs(J_fd).max())


def test_ports_and_row_major_layout(system):
    sys, _ = system
    assert sys.GetInputPort("joint_positions").size() == 6
    assert sys.GetOutputPort("jacobian").size() == 4 * 5 * 6
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("joint_positions").FixValue(ctx, CASE1_INITIAL)
    flat = np.asarray(sys.GetOutputPort("jacobian").Eval(ctx))
    np.testing.assert_array_equal(flat.reshape(20, 6), sys.jacobian_at(CASE1_INITIAL))


def test_point_behind_a_camera_gives_nan_rows(system):
    sys, cams = system
    cam = cams[0]
    behind = PinholeCamera(
        cam.width,
        cam.height,
        cam.fx,
        cam.fy,
        cam.cx,
        cam.cy,
        cam.X_WC @ np.diag([-1.0, 1.0, -1.0, 1.0]),
    )  # turned around
    plant = sys._plant
    flipped = TrueImageJacobian(plant, sys._arm, [plant.GetFrameByName("led0")], behind, cam)
    J = flipped.jacobian_at(CASE1_INITIAL)
    assert np.all(np.isnan(J[:2])) and np.all(np.isfinite(J[2:]))


def test_rejects_unfinalized_plant():
    plant = MultibodyPlant(0.0)
    robot = R.add_robot(plant)
    cam = PinholeCamera.from_pose(300, 300, 700.0, (0, 0, 0), (0, 0, 0))
    with pytest.raises(DrakeIbvsError, match="finalized"):
        TrueImageJacobian(plant, robot.arm, robot.led_frames, cam, cam)


def _evaluate(system, q):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("joint_positions").FixValue(ctx, q)
    return np.asarray(system.GetOutputPort("jacobian").Eval(ctx)).reshape(20, 6)


def test_desired_and_mean_policies_take_j_at_the_goal(parts, system):
    plant, robot, cams = parts
    current, _ = system
    arm, frames = robot.arm, robot.led_frames
    desired = TrueImageJacobian(plant, arm, frames, *cams, at="desired", goal_q=CASE1_GOAL)
    mean = TrueImageJacobian(plant, arm, frames, *cams, at="mean", goal_q=CASE1_GOAL)
    J_now, J_goal = current.jacobian_at(CASE1_INITIAL), current.jacobian_at(CASE1_GOAL)
    assert np.abs(J_now - J_goal).max() > 10.0  # px/rad: the policies differ on this task
    # Constant: the same J_goal wherever the arm is.
    np.testing.assert_array_equal(_evaluate(desired, CASE1_INITIAL), J_goal)
    np.testing.assert_array_equal(_evaluate(desired, CASE1_INITIAL + 0.3), J_goal)
    np.testing.assert_allclose(_evaluate(mean, CASE1_INITIAL), 0.5 * (J_now + J_goal))
    np.testing.assert_allclose(_evaluate(current, CASE1_INITIAL), J_now)


def test_rejects_unknown_policy_or_missing_goal(parts):
    plant, robot, cams = parts
    arm, frames = robot.arm, robot.led_frames
    with pytest.raises(DrakeIbvsError, match="at must be one of"):
        TrueImageJacobian(plant, arm, frames, *cams, at="initial", goal_q=CASE1_GOAL)
    with pytest.raises(DrakeIbvsError, match="give goal_q"):
        TrueImageJacobian(plant, arm, frames, *cams, at="desired")
