"""The PUMA-560, its LED gripper and the work cell, loaded into a ``MultibodyPlant``.

The model files live in the ``drake_ibvs.models`` package (the top-level ``models/`` folder);
``models/README.md`` documents every number in them.  This module is ground truth for the
simulator, the metrics and the tests only: nothing in the planner, the Jacobian estimator or the
controller may read it (docs/design.md §1).

Frames (all right-handed, metres and radians):

* ``base_link`` = world: z up, origin on the floor under the joint-1 axis.
* ``link1`` ... ``link6``: the URDF body frames are the *modified* DH (Craig) frames derived from
  the standard DH table: body frame of ``linkI`` = standard DH frame I-1 rotated by q_I and moved
  d_I along its z axis, so joint I turns about the body z axis.  A URDF child frame always lies on
  its joint's axis, so it cannot be the standard DH frame I where a_I != 0 (links 2 and 3).  The
  standard DH frames are added as fixed frames ``dh1`` ... ``dh6`` (``RobotModel.dh_frames``);
  ``dh6`` coincides with the ``link6`` body frame, the flange (at the wrist centre, d6 = 0).
* ``gripper_base`` is welded to the flange with the identity; ``tool`` and ``led0`` ... ``led4``
  are fixed frames of the gripper.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from importlib.resources import files
from typing import Literal

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, Frame, ModelInstanceIndex, RevoluteJoint
from pydrake.systems.framework import Context

# --------------------------------------------------------------------------------------------
# Kinematic model (standard DH, Corke & Armstrong-Helouvry 1994 / Corke's Robotics Toolbox).
# T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); offsets are zero.
# --------------------------------------------------------------------------------------------
DH_A = np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0])
DH_D = np.array([0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0])

JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
LINK_NAMES = tuple(f"link{i}" for i in range(1, 7))

#: The real PUMA-560 joint ranges (rad), as written in the URDF.
PUMA_JOINT_LIMITS = np.radians(
    [[-160.0, 160.0], [-45.0, 225.0], [-225.0, 45.0], [-110.0, 170.0], [-100.0, 100.0],
     [-266.0, 266.0]]
)

# --------------------------------------------------------------------------------------------
# Gripper markers.
# --------------------------------------------------------------------------------------------
LED_NAMES = tuple(f"led{i}" for i in range(5))
#: RGB in [0, 1] of led0 ... led4 (red, green, blue, yellow, magenta), as in gripper.sdf.
LED_COLORS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]
)
#: LED sphere radius (m), as in gripper.sdf.
LED_RADIUS = 0.009
#: LED centres in the gripper (= flange) frame (m), as in gripper.sdf.
LED_POSITIONS_GRIPPER = np.array(
    [[-0.030, 0.000, 0.113], [0.030, 0.000, 0.113], [-0.030, 0.040, 0.095],
     [-0.017, -0.032, 0.058], [0.021, 0.030, 0.063]]
)
#: The knot point used by the metrics.
KNOT_LED = 0

PUMA_URDF = "puma560.urdf"
GRIPPER_SDF = "gripper.sdf"
WORKCELL_SDF = "workcell.sdf"
#: Name under which ``register_model_package`` makes the model folder known to a PackageMap
#: (``package://drake_ibvs_models/puma560.urdf``).
MODELS_PACKAGE = "drake_ibvs_models"


def model_path(name: str) -> str:
    """Absolute path of a file in the ``drake_ibvs.models`` package (e.g. ``"puma560.urdf"``)."""
    path = files("drake_ibvs.models").joinpath(name)
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found in drake_ibvs.models ({path})")
    return str(path)


def register_model_package(package_map) -> None:
    """Add the model folder to a Drake ``PackageMap`` as ``drake_ibvs_models``."""
    folder = str(files("drake_ibvs.models"))
    if not package_map.Contains(MODELS_PACKAGE):
        package_map.Add(MODELS_PACKAGE, folder)


# --------------------------------------------------------------------------------------------
# Cameras (ground truth for the simulator; the controller never sees these numbers).
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """A fixed pinhole camera.  Frame C as Drake's RgbdSensor: z forward, x right, y down.

    ``xyz`` and ``rpy`` give X_WC (Drake ``RollPitchYaw``); the principal point is Drake's
    ``CameraInfo`` default, (width/2 - 0.5, height/2 - 0.5), fx = fy = ``focal_length_px``.
    """

    name: str
    width: int
    height: int
    focal_length_px: float
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]

    def X_WC(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(np.asarray(self.rpy)), np.asarray(self.xyz))

    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        f = self.focal_length_px
        return np.array(
            [[f, 0.0, self.width / 2 - 0.5], [0.0, f, self.height / 2 - 0.5], [0.0, 0.0, 1.0]]
        )

    def fov_y(self) -> float:
        """Vertical field of view (rad), for ``CameraInfo(width, height, fov_y)``."""
        return 2.0 * np.arctan(0.5 * self.height / self.focal_length_px)

    def project(self, p_W: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of world points (N, 3); raises if a point is behind."""
        p_W = np.atleast_2d(np.asarray(p_W, dtype=float))
        X_CW = self.X_WC().inverse()
        p_C = (X_CW.rotation().matrix() @ p_W.T).T + X_CW.translation()
        if np.any(p_C[:, 2] <= 0):
            raise ValueError(f"camera {self.name!r}: a point is behind the camera")
        uvw = (self.K() @ p_C.T).T
        return uvw[:, :2] / uvw[:, 2:3]

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _look_at(name, eye, target, focal_length_px, width=300, height=300) -> CameraSpec:
    """Camera at ``eye`` with its optical axis through ``target`` and image rows horizontal."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rpy = RollPitchYaw(RotationMatrix(np.column_stack([x, y, z]))).vector()
    return CameraSpec(
        name, width, height, float(focal_length_px), tuple(float(v) for v in eye),
        tuple(float(v) for v in rpy),
    )


#: The two default cameras (models/README.md, "Cameras"): 300 x 300 px, fx = fy = 700 px
#: (vertical field of view 24.2 deg), both aimed at the fixation point (0.12, -0.18, 1.26) m
#: from 1.0 m height on the -x side, where the gripper's approach axis points in all scenario
#: poses; baseline 0.507 m, vergence 28 deg, distance to the fixation point 1.03 m.
DEFAULT_CAMERAS: list[CameraSpec] = [
    CameraSpec("left", 300, 300, 700.0, (-0.88, -0.18, 1.00), (-1.3164, 0.0, -1.5708)),
    CameraSpec("right", 300, 300, 700.0, (-0.75, -0.67, 1.00), (-1.3161, 0.0, -1.0579)),
]
#: The point both default cameras look at (m, world).
DEFAULT_FIXATION_POINT = (0.12, -0.18, 1.26)


# --------------------------------------------------------------------------------------------
# Loading.
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass
class RobotModel:
    """Handles to the PUMA-560 + gripper (+ work cell) inside one ``MultibodyPlant``."""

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


def add_robot(
    plant: MultibodyPlant,
    *,
    add_workcell: bool = True,
    position_limits: Literal["none", "puma"] = "none",
    parser: Parser | None = None,
) -> RobotModel:
    """Parse the PUMA-560, weld its base to the world, weld the gripper to the flange, and
    (optionally) add the static work cell.  Call before ``plant.Finalize()``.

    ``position_limits``: ``"none"`` (default) removes the joint position limits from the plant,
    because the paper's scenarios start at q5 = 111.6 deg, beyond the PUMA's +-100 deg, and a
    discrete ``MultibodyPlant`` enforces URDF limits as constraints (it throws joint 5 across its
    range within 10 ms).  ``"puma"`` keeps the real limits written in the URDF.  Velocity limits
    are informative only (Drake does not enforce them); effort limits are enforced by Drake.
    """
    if plant.is_finalized():
        raise ValueError("add_robot() needs a MultibodyPlant that is not finalized yet")
    if position_limits not in ("none", "puma"):
        raise ValueError(f"position_limits must be 'none' or 'puma', not {position_limits!r}")
    parser = parser or Parser(plant)
    (arm,) = parser.AddModels(model_path(PUMA_URDF))
    (gripper,) = parser.AddModels(model_path(GRIPPER_SDF))
    workcell = None
    if add_workcell:
        (workcell,) = parser.AddModels(model_path(WORKCELL_SDF))

    base_frame = plant.GetFrameByName("base_link", arm)
    plant.WeldFrames(plant.world_frame(), base_frame, RigidTransform())
    flange_frame = plant.GetFrameByName("link6", arm)
    plant.WeldFrames(flange_frame, plant.GetFrameByName("gripper_base", gripper),
                     RigidTransform())

    joints = [plant.GetJointByName(name, arm) for name in JOINT_NAMES]
    if position_limits == "none":
        for joint in joints:
            joint.set_position_limits([-np.inf], [np.inf])

    dh_frames = []
    for i, name in enumerate(LINK_NAMES):
        X_BD = RigidTransform(RotationMatrix.MakeXRotation(DH_ALPHA[i]), [DH_A[i], 0.0, 0.0])
        body_frame = plant.GetFrameByName(name, arm)
        dh_frames.append(
            plant.AddFrame(FixedOffsetFrame(f"dh{i + 1}", body_frame, X_BD))
        )

    return RobotModel(
        arm=arm,
        gripper=gripper,
        workcell=workcell,
        joints=joints,
        base_frame=base_frame,
        flange_frame=flange_frame,
        tool_frame=plant.GetFrameByName("tool", gripper),
        led_frames=[plant.GetFrameByName(name, gripper) for name in LED_NAMES],
        dh_frames=dh_frames,
    )


def set_joint_positions(
    plant: MultibodyPlant, plant_context: Context, robot: RobotModel, q: Sequence[float]
) -> None:
    """Set the six arm joint angles (rad) in ``plant_context``."""
    plant.SetPositions(plant_context, robot.arm, np.asarray(q, dtype=float))


def led_positions(plant: MultibodyPlant, plant_context: Context, robot: RobotModel) -> np.ndarray:
    """World positions (5, 3) of the LED centres led0 ... led4."""
    world = plant.world_frame()
    return np.array(
        [plant.CalcRelativeTransform(plant_context, world, f).translation()
         for f in robot.led_frames]
    )


# --------------------------------------------------------------------------------------------
# Pure-numpy kinematics (reference for the tests; no Drake).
# --------------------------------------------------------------------------------------------
def dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) (4x4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [[ct, -st * ca, st * sa, a * ct],
         [st, ct * ca, -ct * sa, a * st],
         [0.0, sa, ca, d],
         [0.0, 0.0, 0.0, 1.0]]
    )


def dh_forward_kinematics(q: Sequence[float], n: int = 6) -> np.ndarray:
    """Pose (4x4) of standard DH frame ``n`` (default 6, the flange) in the world (= base)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (6,):
        raise ValueError(f"q must have 6 joint angles, got shape {q.shape}")
    T = np.eye(4)
    for i in range(n):
        T = T @ dh_transform(DH_A[i], DH_D[i], DH_ALPHA[i], q[i])
    return T


def led_positions_from_q(q: Sequence[float]) -> np.ndarray:
    """World LED centres (5, 3) from the DH model and ``LED_POSITIONS_GRIPPER`` (no Drake)."""
    T = dh_forward_kinematics(q)
    return LED_POSITIONS_GRIPPER @ T[:3, :3].T + T[:3, 3]
