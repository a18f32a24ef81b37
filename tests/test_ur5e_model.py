"""The UR5e model (models/ur5e.urdf, drake_ibvs.station.ur5e) against its published numbers."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.station import make_station
from drake_ibvs.station import robot as R
from drake_ibvs.station import ur5e as U
from drake_ibvs.station.arms import UR5E
from drake_ibvs.station.cameras import DEFAULT_RIGS
from drake_ibvs.vision.pinhole import CameraRig, PinholeCamera

# Universal Robots' published UR5e values, typed again here so that the constants are checked.
PUBLISHED_A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
PUBLISHED_D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
PUBLISHED_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
PUBLISHED_MASS = [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]


@pytest.fixture(scope="module")
def model():
    plant = MultibodyPlant(0.0)
    robot = R.add_robot(plant, UR5E)
    plant.Finalize()
    return plant, robot, plant.CreateDefaultContext()


def _numpy_dh(q: np.ndarray, n: int) -> np.ndarray:
    """Standard-DH forward kinematics of the published table, written out independently."""
    T = np.eye(4)
    table = zip(PUBLISHED_A, PUBLISHED_D, PUBLISHED_ALPHA, q, strict=True)
    for a, d, alpha, theta in list(table)[:n]:
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0, sa, ca, d],
                [0, 0, 0, 1],
            ]
        )
    return T


def test_constants_are_the_published_table():
    np.testing.assert_array_equal(U.UR5E_DH_A, PUBLISHED_A)
    np.testing.assert_array_equal(U.UR5E_DH_D, PUBLISHED_D)
    np.testing.assert_array_equal(U.UR5E_DH_ALPHA, PUBLISHED_ALPHA)
    np.testing.assert_array_equal(U.UR5E_MASS, PUBLISHED_MASS)


def test_plant_has_six_joints_and_the_welded_gripper(model):
    plant, robot, _ = model
    assert plant.num_positions() == 6 and plant.num_velocities() == 6
    assert plant.num_actuators() == 6
    assert [j.name() for j in robot.joints] == list(UR5E.joint_names)
    assert all(isinstance(j, RevoluteJoint) for j in robot.joints)
    assert plant.num_positions(robot.gripper) == 0
    assert robot.flange_frame.name() == "link6"
    assert [f.name() for f in robot.dh_frames] == [f"dh{i}" for i in range(1, 7)]
    for body in (plant.get_body(i) for i in plant.GetBodyIndices(robot.arm)):
        assert not plant.GetCollisionGeometriesForBody(body)


def test_forward_kinematics_matches_the_published_dh_table(model):
    plant, robot, context = model
    world = plant.world_frame()
    rng = np.random.default_rng(5)
    for q in rng.uniform(-2 * np.pi, 2 * np.pi, (100, 6)):
        plant.SetPositions(context, robot.arm, q)
        X_WF = plant.CalcRelativeTransform(context, world, robot.flange_frame)  # noqa: N806
        np.testing.assert_allclose(X_WF.GetAsMatrix4(), _numpy_dh(q, 6), atol=1e-9)
        np.testing.assert_allclose(UR5E.forward_kinematics(q), _numpy_dh(q, 6), atol=1e-12)
        for i, frame in enumerate(robot.dh_frames):
            X_WD = plant.CalcRelativeTransform(context, world, frame)  # noqa: N806
            np.testing.assert_allclose(X_WD.GetAsMatrix4(), _numpy_dh(q, i + 1), atol=1e-9)


def test_zero_pose_is_the_arm_stretched_along_minus_x():
    # At q = 0 the upper arm and forearm lie along -x at shoulder height; the wrist offsets
    # d4 and d6 go along -y, d5 down the wrist-2 axis.
    T = UR5E.forward_kinematics(np.zeros(6))  # noqa: N806
    np.testing.assert_allclose(
        T[:3, 3], [-0.425 - 0.3922, -0.1333 - 0.0996, 0.1625 - 0.0997], atol=1e-12
    )


def test_masses_centres_of_mass_and_inertias(model):
    plant, robot, context = model
    for i, name in enumerate(UR5E.link_names):
        body = plant.GetBodyByName(name, robot.arm)
        assert body.default_mass() == pytest.approx(PUBLISHED_MASS[i], abs=1e-12)
        M_BBo_B = body.CalcSpatialInertiaInBodyFrame(context)  # noqa: N806
        assert M_BBo_B.IsPhysicallyValid()
        X_BD = robot.dh_frames[i].GetFixedPoseInBodyFrame()  # noqa: N806
        M_DDo_D = M_BBo_B.ReExpress(X_BD.rotation().inverse()).Shift(  # noqa: N806
            X_BD.rotation().inverse() @ X_BD.translation()
        )
        np.testing.assert_allclose(M_DDo_D.get_com(), U.UR5E_COM[i], atol=1e-12)
        I_D = M_DDo_D.Shift(M_DDo_D.get_com()).CalcRotationalInertia().CopyToFullMatrix3()  # noqa: N806
        ixx, iyy, izz, ixy, ixz, iyz = U.UR5E_INERTIA[i]
        expected = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(I_D, expected, atol=1e-12)


def test_joint_limits_are_as_written(model):
    plant, robot, _ = model
    for i, joint in enumerate(robot.joints):
        np.testing.assert_allclose(joint.position_lower_limits(), [U.UR5E_JOINT_LIMITS[i, 0]])
        np.testing.assert_allclose(joint.position_upper_limits(), [U.UR5E_JOINT_LIMITS[i, 1]])
        np.testing.assert_allclose(joint.velocity_upper_limits(), [np.pi])  # 180 deg/s
        actuator = plant.get_joint_actuator(plant.GetJointActuatorIndices(robot.arm)[i])
        assert actuator.joint().name() == joint.name()
        assert actuator.effort_limit() == pytest.approx(U.UR5E_EFFORT_LIMITS[i])
    np.testing.assert_allclose(
        np.degrees(U.UR5E_JOINT_LIMITS[:, 1]), [360, 360, 180, 360, 360, 360]
    )
    np.testing.assert_array_equal(U.UR5E_JOINT_LIMITS[:, 0], -U.UR5E_JOINT_LIMITS[:, 1])
    np.testing.assert_array_equal(U.UR5E_EFFORT_LIMITS, [150, 150, 150, 28, 28, 28])


def test_gripper_leds_and_tool_on_the_flange(model):
    plant, robot, context = model
    world = plant.world_frame()
    rng = np.random.default_rng(7)
    for q in rng.uniform(-np.pi, np.pi, (10, 6)):
        plant.SetPositions(context, robot.arm, q)
        T = _numpy_dh(q, 6)  # noqa: N806
        np.testing.assert_allclose(
            np.array(
                [
                    plant.CalcRelativeTransform(context, world, f).translation()
                    for f in robot.led_frames
                ]
            ),
            R.LED_POSITIONS_GRIPPER @ T[:3, :3].T + T[:3, 3],
            atol=1e-9,
        )
        np.testing.assert_allclose(
            R.led_positions_from_q(q, UR5E),
            R.LED_POSITIONS_GRIPPER @ T[:3, :3].T + T[:3, 3],
            atol=1e-12,
        )
        X_WT = plant.CalcRelativeTransform(context, world, robot.tool_frame)  # noqa: N806
        np.testing.assert_allclose(
            X_WT.translation(), T[:3, :3] @ [0, 0, 0.09] + T[:3, 3], atol=1e-9
        )


def test_task_is_a_large_pose_discrepancy_in_view():
    T0, T1 = (UR5E.forward_kinematics(q) for q in (U.UR5E_INITIAL_Q, U.UR5E_GOAL_Q))  # noqa: N806
    knot0, knot1 = (
        R.led_positions_from_q(q, UR5E)[R.KNOT_LED] for q in (U.UR5E_INITIAL_Q, U.UR5E_GOAL_Q)
    )
    assert np.linalg.norm(knot1 - knot0) >= 0.300
    cos_angle = (np.trace(T1[:3, :3] @ T0[:3, :3].T) - 1) / 2
    assert np.degrees(np.arccos(cos_angle)) >= 60.0
    cameras = CameraRig(
        [
            PinholeCamera.from_pose(c.width, c.height, c.focal_length_px, c.xyz, c.rpy)
            for c in DEFAULT_RIGS["ur5e"]
        ]
    )
    for q in (U.UR5E_INITIAL_Q, U.UR5E_GOAL_Q):
        uv, depth = cameras.project(R.led_positions_from_q(q, UR5E))
        assert np.all(depth > 0)
        assert cameras.in_image(uv, margin_px=20.0).all()
    # The left camera is the one on the -y side: image x grows with world y.
    assert (
        DEFAULT_RIGS["ur5e"][0].name == "left"
        and DEFAULT_RIGS["ur5e"][0].xyz[1] < DEFAULT_RIGS["ur5e"][1].xyz[1]
    )
    for q in (U.UR5E_INITIAL_Q, U.UR5E_GOAL_Q):
        assert np.all(q > U.UR5E_JOINT_LIMITS[:, 0]) and np.all(q < U.UR5E_JOINT_LIMITS[:, 1])
        assert abs(np.sin(q[4])) > 0.5 and abs(np.sin(q[2])) > 0.5  # wrist and elbow bent


def test_proposed_scenario_holds_the_task_and_cameras():
    scenario = load_scenario("ur5e-case1")
    assert scenario.robot == "ur5e"
    np.testing.assert_array_equal(scenario.initial_q, U.UR5E_INITIAL_Q)
    np.testing.assert_array_equal(scenario.goal_q, U.UR5E_GOAL_Q)
    for config, spec in zip(scenario.cameras, DEFAULT_RIGS["ur5e"], strict=True):
        assert config.name == spec.name
        assert (config.width, config.height) == (spec.width, spec.height)
        assert config.focal_length_px == spec.focal_length_px
        np.testing.assert_array_equal(config.xyz, spec.xyz)
        np.testing.assert_array_equal(config.rpy, spec.rpy)


def test_rendered_start_image_shows_every_led_in_both_cameras():
    """ur5e-case1 with rendered features: at the initial pose the extractor finds all five
    LEDs in both images (nothing of the arm or the gripper hides one), each within 1 px of
    its projected centre."""
    scenario = load_scenario("ur5e-case1").with_overrides({"features": {"source": "rendered"}})
    station = make_station(scenario)  # the plant starts at initial_q
    context = station.CreateDefaultContext()
    images = [
        sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context)).data
        for sensor in station.sensors
    ]
    seen, visibility = station.feature_source.extract(*images)
    leds = R.led_positions_from_q(U.UR5E_INITIAL_Q, UR5E)
    projected = np.concatenate([camera.project(leds)[0].ravel() for camera in station.cameras])
    np.testing.assert_array_equal(visibility, 1.0)
    np.testing.assert_allclose(seen, projected, atol=1.0)


@pytest.mark.parametrize("q", [U.UR5E_INITIAL_Q, U.UR5E_GOAL_Q], ids=["initial", "goal"])
def test_task_poses_are_held_in_a_discrete_plant(q):
    # Gravity compensation at the scenario's plant step (5 ms), URDF limits kept: nothing moves.
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.005)
    robot = R.add_robot(plant, UR5E)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.arm, q)
    tau = -plant.CalcGravityGeneralizedForces(context)
    assert np.all(np.abs(tau) < 0.5 * U.UR5E_EFFORT_LIMITS)
    source = builder.AddSystem(ConstantVectorSource(tau))
    builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, robot.arm, q)
    simulator.AdvanceTo(0.5)
    np.testing.assert_allclose(plant.GetPositions(plant_context), q, atol=1e-6)


def test_computed_torque_servo_tracks_a_move_across_the_task():
    # The diagram's servo law (InverseDynamicsController, wn = 30 rad/s, zeta = 1) on this
    # model, 5 ms steps: a 2 s joint-space ramp from initial_q to goal_q is tracked closely.
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.005)
    robot = R.add_robot(plant, UR5E)
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    R.add_robot(control_plant, UR5E)
    control_plant.Finalize()
    wn = 30.0
    servo = builder.AddSystem(
        InverseDynamicsController(control_plant, [wn**2] * 6, [0.0] * 6, [2 * wn] * 6, False)
    )
    q0, q1, duration = U.UR5E_INITIAL_Q, U.UR5E_GOAL_Q, 2.0
    times = [0.0, duration, duration + 1.0]
    ramp = PiecewisePolynomial.FirstOrderHold(times, np.column_stack([q0, q1, q1]))
    desired = builder.AddSystem(TrajectorySource(ramp, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(robot.arm), servo.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(), servo.get_input_port_desired_state())
    builder.Connect(servo.get_output_port_control(), plant.get_actuation_input_port(robot.arm))
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, robot.arm, q0)
    worst = 0.0
    for t in np.arange(0.1, duration + 1.0, 0.1):
        simulator.AdvanceTo(t)
        error = plant.GetPositions(plant_context) - ramp.value(t).ravel()
        worst = max(worst, float(np.abs(error).max()))
    # The error follows the ramp's speed (its velocity steps at the ends): 5.0e-3 s times the
    # fastest joint's speed measured (4.0e-3 rad at 0.80 rad/s).
    speed = float(np.abs(q1 - q0).max()) / duration
    assert worst < 7e-3 * speed
    np.testing.assert_allclose(plant.GetPositions(plant_context), q1, atol=1e-4)
