"""An arm, its LED gripper and the work cell, loaded into a ``MultibodyPlant``.

Ground truth for the simulator, the metrics and the tests only: nothing in the planner, the
Jacobian estimator or the controller may read it (docs/design.md §1).

Frames (right-handed, metres and radians):

* ``base_link`` = world: z up, origin on the floor under the joint-1 axis.
* ``link1`` ... ``link6``: modified-DH body frames (:mod:`drake_ibvs.station.arms`); the
  standard DH frames are the fixed frames ``dh1`` ... ``dh6`` (``RobotModel.dh_frames``),
  ``dh6`` the flange.
* ``gripper_base`` is welded to the flange (``link6``, which is ``dh6`` on both arms);
  ``tool`` and ``led0`` ... ``led4`` are fixed frames of the gripper.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from importlib.resources import files

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, Frame, ModelInstanceIndex, RevoluteJoint
from scipy.spatial.transform import Rotation, Slerp

from drake_ibvs.station.arms import PUMA560, Arm

__all__ = [
    "GRIPPER_SDF",
    "KNOT_LED",
    "LED_COLORS",
    "LED_NAMES",
    "LED_POSITIONS_GRIPPER",
    "LED_RADIUS",
    "FramePositions",
    "RobotModel",
    "add_robot",
    "led_positions_at_poses",
    "led_positions_from_q",
    "model_path",
    "straight_path_poses",
]

LED_NAMES = tuple(f"led{i}" for i in range(5))
#: RGB in [0, 1] of led0 ... led4 (red, green, blue, yellow, magenta), as in gripper.sdf.
LED_COLORS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]
)
#: LED sphere radius (m), as in gripper.sdf.
LED_RADIUS = 0.009
#: (5, 3) LED centres in the gripper (= flange) frame (m), as in gripper.sdf.
LED_POSITIONS_GRIPPER = np.array(
    [[-0.030, 0.000, 0.113], [0.030, 0.000, 0.113], [-0.030, 0.040, 0.095],
     [-0.017, -0.032, 0.058], [0.021, 0.030, 0.063]]
)  # fmt: skip
#: The knot point used by the metrics.
KNOT_LED = 0

GRIPPER_SDF = "gripper.sdf"
WORKCELL_SDF = "workcell.sdf"


def model_path(name: str) -> str:
    """Absolute path of a file in the ``drake_ibvs.models`` package (e.g. ``"puma560.urdf"``)."""
    path = files("drake_ibvs.models").joinpath(name)
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found in drake_ibvs.models ({path})")
    return str(path)


@dataclasses.dataclass
class RobotModel:
    """Handles to the arm + gripper (+ work cell) inside one ``MultibodyPlant``."""

    arm_description: Arm
    arm: ModelInstanceIndex
    gripper: ModelInstanceIndex
    workcell: ModelInstanceIndex | None
    joints: list[RevoluteJoint]
    base_frame: Frame
    flange_frame: Frame
    tool_frame: Frame
    led_frames: list[Frame]
    dh_frames: list[Frame]

    @property
    def knot_frame(self) -> Frame:
        return self.led_frames[KNOT_LED]

    @property
    def joint_limits(self) -> np.ndarray:
        """(6, 2) rad, as written in the model file."""
        return np.asarray(self.arm_description.joint_limits, dtype=float)


def add_robot(
    plant: MultibodyPlant,
    arm: Arm = PUMA560,
    *,
    add_workcell: bool | None = None,
    keep_position_limits: bool | None = None,
    parser: Parser | None = None,
) -> RobotModel:
    """Parse the arm, weld its base to the world and the gripper to its flange, and
    (optionally) add the static work cell. Call before ``plant.Finalize()``.

    ``add_workcell`` and ``keep_position_limits`` default to the arm's (``Arm``). Without
    position limits the plant moves freely: the paper's scenarios start at q5 = 111.6 deg,
    beyond the PUMA's +-100 deg, and a discrete ``MultibodyPlant`` enforces URDF limits as
    constraints (it throws joint 5 across its range within 10 ms). Velocity limits are
    informative only (Drake does not enforce them); effort limits are enforced.
    """
    add_workcell = arm.workcell if add_workcell is None else add_workcell
    keep_position_limits = (
        arm.keep_position_limits if keep_position_limits is None else keep_position_limits
    )
    if plant.is_finalized():
        raise ValueError("add_robot() needs a MultibodyPlant that is not finalized yet")
    parser = parser or Parser(plant)
    (arm_instance,) = parser.AddModels(model_path(arm.urdf))
    (gripper,) = parser.AddModels(model_path(GRIPPER_SDF))
    workcell = None
    if add_workcell:
        (workcell,) = parser.AddModels(model_path(WORKCELL_SDF))

    base_frame = plant.GetFrameByName(arm.base_link, arm_instance)
    plant.WeldFrames(plant.world_frame(), base_frame, RigidTransform())
    joints = [plant.GetJointByName(name, arm_instance) for name in arm.joint_names]
    if not keep_position_limits:
        for joint in joints:
            joint.set_position_limits([-np.inf], [np.inf])
    dh_frames = []
    for i, name in enumerate(arm.link_names):
        X_BD = RigidTransform(RotationMatrix.MakeXRotation(arm.dh_alpha[i]), [arm.dh_a[i], 0, 0])
        body_frame = plant.GetFrameByName(name, arm_instance)
        dh_frames.append(plant.AddFrame(FixedOffsetFrame(f"dh{i + 1}", body_frame, X_BD)))
    flange_frame = plant.GetFrameByName(arm.flange_link, arm_instance)
    plant.WeldFrames(flange_frame, plant.GetFrameByName("gripper_base", gripper), RigidTransform())
    return RobotModel(
        arm_description=arm,
        arm=arm_instance,
        gripper=gripper,
        workcell=workcell,
        joints=joints,
        base_frame=base_frame,
        flange_frame=flange_frame,
        tool_frame=plant.GetFrameByName("tool", gripper),
        led_frames=[plant.GetFrameByName(name, gripper) for name in LED_NAMES],
        dh_frames=dh_frames,
    )


class FramePositions:
    """World poses of robot frames at given joint angles, from a private plant context.

    For analysis and task generation after (or outside) a simulation: ground truth.
    """

    def __init__(self, plant: MultibodyPlant, robot: RobotModel) -> None:
        self._plant = plant
        self._arm = robot.arm
        self._context = plant.CreateDefaultContext()
        self._world = plant.world_frame()

    def poses(self, q: Sequence[float], frames: Sequence[Frame]) -> list[RigidTransform]:
        """X_WF of each frame at arm positions q (6,) rad."""
        self._plant.SetPositions(self._context, self._arm, np.asarray(q, dtype=float))
        return [
            self._plant.CalcRelativeTransform(self._context, self._world, frame) for frame in frames
        ]

    def positions(self, q: Sequence[float], frames: Sequence[Frame]) -> np.ndarray:
        """(len(frames), 3) world origins of the frames at arm positions q (m)."""
        return np.array([X.translation() for X in self.poses(q, frames)])

    def path(self, qs: np.ndarray, frame: Frame) -> np.ndarray:
        """(K, 3) world origin of one frame along joint samples qs (K, 6) (m)."""
        return np.array([self.positions(q, [frame])[0] for q in np.asarray(qs)]).reshape(-1, 3)


def led_positions_from_q(q: Sequence[float], arm: Arm = PUMA560) -> np.ndarray:
    """(5, 3) world LED centres from the DH model and ``LED_POSITIONS_GRIPPER`` (no Drake)."""
    T = arm.forward_kinematics(q)
    return LED_POSITIONS_GRIPPER @ T[:3, :3].T + T[:3, 3]


def led_positions_at_poses(poses: np.ndarray) -> np.ndarray:
    """(K, 5, 3) world LED centres at K flange poses (K, 4, 4)."""
    poses = np.asarray(poses, dtype=float)
    return LED_POSITIONS_GRIPPER @ np.swapaxes(poses[:, :3, :3], 1, 2) + poses[:, None, :3, 3]


def straight_path_poses(
    arm: Arm, initial_q: Sequence[float], goal_q: Sequence[float], fractions, knot_index: int
) -> np.ndarray:
    """(K, 4, 4) flange poses on the straight path from ``initial_q`` to ``goal_q``, at the K
    ``fractions`` (0..1) of the way: the path the planner synthesises (docs/design.md §2).

    The LED ``knot_index`` is at ``(1 - s) p0 + s p1`` and the orientation at the slerp
    ``R0 (R0^T R1)^s``: the gripper turns uniformly about one axis, through the knot LED.
    Ground truth from the DH model, for task generation and evaluation.
    """
    fractions = np.asarray(fractions, dtype=float)
    T0, T1 = arm.forward_kinematics(initial_q), arm.forward_kinematics(goal_q)
    knot = LED_POSITIONS_GRIPPER[knot_index]
    knot0, knot1 = T0[:3, :3] @ knot + T0[:3, 3], T1[:3, :3] @ knot + T1[:3, 3]
    key_rotations = Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]]))
    rotations = Slerp([0.0, 1.0], key_rotations)(fractions).as_matrix()  # (K, 3, 3)
    knots = (1.0 - fractions)[:, None] * knot0 + fractions[:, None] * knot1  # (K, 3)
    poses = np.tile(np.eye(4), (len(fractions), 1, 1))
    poses[:, :3, :3] = rotations
    poses[:, :3, 3] = knots - rotations @ knot
    return poses
