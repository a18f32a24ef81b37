"""The simulated arm's joint servo: a joint-velocity command in, joint torques out.

The commanded joint velocity is integrated at the plant step by a ``DiscreteTimeIntegrator``
(plus the constant initial q) into the desired state x_d = [q_d, q_dot_cmd]; the desired
acceleration is the PD law vd* = kp (q_d - q) + kd (v_d - v) (a ``MatrixGain`` on [x_d, x])
with kp = wn^2, kd = 2 zeta wn, and Drake's ``InverseDynamics`` (mode ``kInverseDynamics``, on
the plant's own model) turns it into tau = M(q) vd* + C(q, v) v - tau_g(q), applied to the
arm's actuation port (so the URDF effort limits are enforced). Why:

* computed torque decouples the joints into identical, critically damped error dynamics
  (wn = 30 rad/s: errors decay with 33 ms on every joint, whatever its inertia and gravity
  load; the velocity feed-forward tracks a ramp without lag), so the arm follows the visual
  controller like the paper's ideal joint-velocity loop until an effort limit saturates;
* it is the law of Drake's ``InverseDynamicsController`` with ki = 0, built from the same
  parts without its PID integrator, whose continuous state would make the Simulator
  integrate an ODE between the plant's discrete steps (+30 % cost, measured);
* it uses the arm's joint-space model only, as a real arm controller would: no camera, no
  LED, no Cartesian quantity.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    DiscreteTimeIntegrator,
    MatrixGain,
    Multiplexer,
)

from drake_ibvs.station.config import PlantConfig
from drake_ibvs.station.robot import RobotModel

__all__ = ["JointServoPorts", "add_joint_servo"]


@dataclasses.dataclass(frozen=True)
class JointServoPorts:
    """The servo's ports inside the builder: connect the command to both inputs."""

    position_command: InputPort  # q_dot -> the integrator
    velocity_command: InputPort  # q_dot -> v_d of the PD law
    desired_positions: OutputPort  # q_d (6,)


def add_joint_servo(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    robot: RobotModel,
    config: PlantConfig,
    initial_q: np.ndarray,
) -> JointServoPorts:
    """Add q_dot command -> desired state -> PD + inverse dynamics -> actuation."""
    n = plant.num_velocities(robot.arm)
    kp = config.servo_natural_frequency**2
    kd = 2.0 * config.servo_damping_ratio * config.servo_natural_frequency
    integrator = builder.AddNamedSystem(
        "servo_integrator", DiscreteTimeIntegrator(n, config.time_step)
    )
    q_start = builder.AddNamedSystem(
        "servo_initial_q", ConstantVectorSource(np.asarray(initial_q, dtype=float))
    )
    q_desired = builder.AddNamedSystem("servo_desired_q", Adder(2, n))
    builder.Connect(integrator.get_output_port(), q_desired.get_input_port(0))
    builder.Connect(q_start.get_output_port(), q_desired.get_input_port(1))

    # [q_d, v_d, q, v] -> vd* = kp (q_d - q) + kd (v_d - v)
    stack = builder.AddNamedSystem("servo_error_mux", Multiplexer([n, n, 2 * n]))
    builder.Connect(q_desired.get_output_port(), stack.get_input_port(0))
    builder.Connect(plant.get_state_output_port(robot.arm), stack.get_input_port(2))
    eye = np.eye(n)
    pd = builder.AddNamedSystem(
        "servo_pd", MatrixGain(np.hstack([kp * eye, kd * eye, -kp * eye, -kd * eye]))
    )
    builder.Connect(stack.get_output_port(), pd.get_input_port())
    # The servo's model is the simulated plant itself (the arm is its only model with degrees
    # of freedom); InverseDynamics keeps a private context of it.
    inverse_dynamics = builder.AddNamedSystem(
        "servo_inverse_dynamics",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics),
    )
    builder.Connect(
        plant.get_state_output_port(), inverse_dynamics.get_input_port_estimated_state()
    )
    builder.Connect(pd.get_output_port(), inverse_dynamics.get_input_port_desired_acceleration())
    builder.Connect(
        inverse_dynamics.get_output_port_generalized_force(),
        plant.get_actuation_input_port(robot.arm),
    )
    return JointServoPorts(
        integrator.get_input_port(), stack.get_input_port(1), q_desired.get_output_port()
    )
