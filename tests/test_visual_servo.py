"""The visual servo alone: a Diagram with pixels and joint readings in, a joint-velocity
command out, reusable without the station (no MultibodyPlant anywhere)."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import AffineSystem, Integrator, ZeroOrderHold

from drake_ibvs.control.exploration import ExplorationSchedule
from drake_ibvs.diagram.servo_config import PlannerConfig
from drake_ibvs.diagram.visual_servo import VisualServo
from drake_ibvs.errors import DrakeIbvsError

PERIOD = 0.1
M = 5


def _port_names(system, kind: str) -> list[str]:
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    return [get(i).get_name() for i in range(count)]


def test_ports_and_no_plant():
    goal = np.linspace(100.0, 200.0, 4 * M)
    servo = VisualServo(goal, camera_period=PERIOD, jacobian="broyden")
    inputs = ["features", "joint_positions", "fresh", "estimator_reset"]
    assert _port_names(servo, "input") == inputs
    assert set(_port_names(servo, "output")) == {
        "joint_velocity_command", "reference", "reference_rate", "jacobian", "plan_timing",
        "waiting", "singular", "joint_limit", "limited_joints",
    }  # fmt: skip
    assert not any(isinstance(s, MultibodyPlant) for s in servo.GetSystems())
    external = VisualServo(goal, camera_period=PERIOD, jacobian="true")
    assert _port_names(external, "input") == ["jacobian", *inputs]
    assert external.estimator is None


def test_stepped_with_fixed_inputs_it_runs_the_exploration_schedule():
    goal = np.linspace(100.0, 200.0, 4 * M)
    servo = VisualServo(goal, camera_period=PERIOD, jacobian="rls")
    context = servo.CreateDefaultContext()
    servo.GetInputPort("features").FixValue(context, goal + 5.0)
    servo.GetInputPort("joint_positions").FixValue(context, np.zeros(6))
    simulator = Simulator(servo, context)
    schedule = ExplorationSchedule(0.1, PERIOD, 6)
    for k in range(1, 12):
        simulator.AdvanceTo(k * PERIOD + 0.5 * PERIOD)
        command = servo.GetOutputPort("joint_velocity_command").Eval(context)
        # The command output holds the value decided at the last sample, kT.
        np.testing.assert_allclose(command, schedule.command(k * PERIOD), atol=1e-12)


def test_bad_arguments_are_clear_errors():
    with pytest.raises(DrakeIbvsError, match="jacobian must be one of"):
        VisualServo(np.zeros(20), camera_period=PERIOD, jacobian="exact")
    with pytest.raises(DrakeIbvsError, match="4M entries"):
        VisualServo(np.zeros(6), camera_period=PERIOD)


def test_servoes_an_affine_camera_to_its_goal_without_a_plant():
    """A toy rig: q' = command, s = A q + b, sampled once a period. Plain IBVS (direct
    reference) with the on-line RLS estimate must reach q_goal: the servo needs nothing but
    its ports."""
    rng = np.random.default_rng(7)
    A = rng.normal(0.0, 80.0, (4 * M, 6))  # px/rad
    b = rng.uniform(50.0, 250.0, 4 * M)
    q_goal = rng.uniform(-0.5, 0.5, 6)
    q_start = q_goal + rng.uniform(-0.3, 0.3, 6)
    builder = DiagramBuilder()
    joints = builder.AddSystem(Integrator(6))
    camera = builder.AddSystem(AffineSystem(D=A, y0=b))
    shutter = builder.AddSystem(ZeroOrderHold(PERIOD, 4 * M))
    servo = builder.AddSystem(
        VisualServo(
            A @ q_goal + b,
            camera_period=PERIOD,
            jacobian="rls",
            planner=PlannerConfig(reference="direct"),
        )
    )
    builder.Connect(joints.get_output_port(), camera.get_input_port())
    builder.Connect(camera.get_output_port(), shutter.get_input_port())
    builder.Connect(shutter.get_output_port(), servo.GetInputPort("features"))
    builder.Connect(joints.get_output_port(), servo.GetInputPort("joint_positions"))
    builder.Connect(servo.GetOutputPort("joint_velocity_command"), joints.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    joints.set_integral_value(joints.GetMyMutableContextFromRoot(context), q_start)
    simulator.AdvanceTo(12.0)
    q = joints.get_output_port().Eval(joints.GetMyContextFromRoot(context))
    assert np.max(np.abs(q - q_goal)) < 1e-3
