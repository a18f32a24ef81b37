"""The UR5e arm: its published kinematic and dynamic constants and its task poses.

The second arm of the project, described like the PUMA-560 (:mod:`drake_ibvs.station.arms`):
a standard-DH table, the URDF ``models/ur5e.urdf`` whose body frames are the modified-DH frames
derived from it (body frame of ``linkI`` = standard DH frame I-1 turned by q_I about its z axis
and moved d_I along it), the same LED gripper welded to the flange (standard DH frame 6, which
here is the ``link6`` body frame, d6 = 0.0996 m out from the wrist-3 joint).
``models/README.md`` ("UR5e") documents every number and its source. Like ``robot.py`` this is
ground truth for the simulator, the metrics and the tests only.

World = base: z up, origin on the floor under the joint-1 axis (the arm stands on the floor).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "UR5E_COM",
    "UR5E_DH_A",
    "UR5E_DH_ALPHA",
    "UR5E_DH_D",
    "UR5E_EFFORT_LIMITS",
    "UR5E_FIXATION_POINT",
    "UR5E_GOAL_Q",
    "UR5E_HOME_Q",
    "UR5E_INERTIA",
    "UR5E_INITIAL_Q",
    "UR5E_JOINT_LIMITS",
    "UR5E_MASS",
    "UR5E_URDF",
    "UR5E_VELOCITY_LIMITS",
]

UR5E_URDF = "ur5e.urdf"

# --------------------------------------------------------------------------------------------
# Kinematics: Universal Robots, "DH parameters for calculations of kinematics and dynamics"
# (UR5e).  Standard DH, T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), offsets zero.
# --------------------------------------------------------------------------------------------
UR5E_DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
UR5E_DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
UR5E_DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

#: Joint ranges (rad) written in the URDF: +-360 deg (the datasheet's) on every joint but the
#: elbow, which the forearm's collision with the upper arm keeps within +-180 deg in practice.
UR5E_JOINT_LIMITS = np.array(
    [
        [-2 * np.pi, 2 * np.pi],
        [-2 * np.pi, 2 * np.pi],
        [-np.pi, np.pi],
        [-2 * np.pi, 2 * np.pi],
        [-2 * np.pi, 2 * np.pi],
        [-2 * np.pi, 2 * np.pi],
    ]
)
#: Datasheet joint speed, 180 deg/s on every joint (rad/s).
UR5E_VELOCITY_LIMITS = np.full(6, np.pi)
#: Datasheet joint torques: size-3 joints 150 N m, size-1 wrist joints 28 N m.
UR5E_EFFORT_LIMITS = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])

# --------------------------------------------------------------------------------------------
# Dynamics: masses and centres of mass as published by Universal Robots (in the standard DH
# frame of each link); inertia tensors about the centre of mass in the same frames, as
# Universal Robots' ROS 2 description gives them (config/ur5e/physical_parameters.yaml,
# "tensor", whose "rotation" is the DH link frame).
# --------------------------------------------------------------------------------------------
UR5E_MASS = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
UR5E_COM = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)
#: (6, 6): ixx, iyy, izz, ixy, ixz, iyz (kg m^2) about the centre of mass, DH link frame.
UR5E_INERTIA = np.array(
    [
        [0.00700210, 0.00648091, 0.00657286, 0.00000073, -0.00001053, 0.00049994],
        [0.01505885, 0.33388086, 0.33247207, -0.00005400, 0.00000563, -0.00000181],
        [0.00399632, 0.07879254, 0.07848510, -0.00001365, 0.00137272, -0.00000660],
        [0.00165491, 0.00135962, 0.00126279, -0.00000282, -0.00000438, 0.00010157],
        [0.00135617, 0.00127827, 0.00096614, -0.00000274, 0.00000444, -0.00005048],
        [0.00018694, 0.00018908, 0.00025756, 0.00000006, -0.00000017, -0.00000092],
    ]
)

# --------------------------------------------------------------------------------------------
# Poses (rad).
# --------------------------------------------------------------------------------------------
#: The arm upright (upper arm and forearm vertical), UR's usual home: singular (q3 = 0, the
#: elbow stretched).
UR5E_HOME_Q = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
#: The ``ur5e-case1`` task (models/README.md, "UR5e task"): elbow up, the gripper in front of
#: the arm (+x) with its approach axis towards the cameras at both ends; the knot LED moves
#: 333 mm and the gripper turns 69.7 deg, with the wrist (|sin q5| >= 0.55) and the elbow
#: (|sin q3| >= 0.62) bent all along the straight path (benchmarks/ur5e_task.py).
UR5E_INITIAL_Q = np.array([2.7511, -1.6590, 2.4708, -1.3715, 0.5878, 2.7269])
UR5E_GOAL_Q = np.array([3.9741, -1.6791, 1.9275, -0.3643, 2.1911, 3.3942])

#: The centre of the LEDs' bounding box over the straight path and the exploration poses (m,
#: world); the cameras stand 1.035 m from it.
UR5E_FIXATION_POINT = (0.397, 0.231, 0.313)
