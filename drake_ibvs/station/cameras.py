"""The station's fixed cameras: their description in a scenario and the default rigs.

(No ``from __future__ import annotations``: ``yaml_load_typed`` reads the field types.)
"""

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.vision.pinhole import PinholeCamera

__all__ = ["DEFAULT_RIGS", "PinholeCameraConfig", "look_at", "rig_cameras"]


@dataclass
class PinholeCameraConfig:
    """One fixed pinhole camera (ground truth for the simulator only).

    Frame C as Drake's ``RgbdSensor``: z forward, x right, y down; the principal point is
    Drake's ``CameraInfo`` default ((width - 1) / 2, (height - 1) / 2), fx = fy.

    Attributes:
        name: "left" or "right" (the first camera is the left one).
        width, height: image size (px).
        focal_length_px: fx = fy (px).
        xyz: camera origin in the world (m).
        rpy: orientation of C in the world, Drake ``RollPitchYaw`` (rad).
    """

    name: str = ""
    width: int = 300
    height: int = 300
    focal_length_px: float = 700.0
    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        self.xyz = [float(v) for v in self.xyz]
        self.rpy = [float(v) for v in self.rpy]

    def validate(self, where: str) -> None:
        """Raise :class:`DrakeIbvsError` naming ``where`` on a bad value."""
        if self.width < 2 or self.height < 2:
            raise DrakeIbvsError(f"{where}: the image must be at least 2 x 2 px.")
        if not (np.isfinite(self.focal_length_px) and self.focal_length_px > 0):
            raise DrakeIbvsError(f"{where}: focal_length_px must be > 0.")
        for key in ("xyz", "rpy"):
            value = np.asarray(getattr(self, key), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise DrakeIbvsError(f"{where}: {key} must be 3 finite numbers.")

    def X_WC(self) -> RigidTransform:  # noqa: N802
        return RigidTransform(RollPitchYaw(np.asarray(self.rpy)), np.asarray(self.xyz))

    def K(self) -> np.ndarray:  # noqa: N802
        """(3, 3) intrinsic matrix."""
        f = self.focal_length_px
        return np.array(
            [[f, 0.0, self.width / 2 - 0.5], [0.0, f, self.height / 2 - 0.5], [0.0, 0.0, 1.0]]
        )

    def fov_y(self) -> float:
        """Vertical field of view (rad), for ``CameraInfo(width, height, fov_y)``."""
        return 2.0 * np.arctan(0.5 * self.height / self.focal_length_px)

    def project(self, p_W: np.ndarray) -> np.ndarray:  # noqa: N803
        """(N, 2) pixels of world points (N, 3); raises if a point is behind the camera."""
        p_W = np.atleast_2d(np.asarray(p_W, dtype=float))  # noqa: N806
        X_CW = self.X_WC().inverse()  # noqa: N806
        p_C = p_W @ X_CW.rotation().matrix().T + X_CW.translation()  # noqa: N806
        if np.any(p_C[:, 2] <= 0):
            raise ValueError(f"camera {self.name!r}: a point is behind the camera")
        uvw = p_C @ self.K().T
        return uvw[:, :2] / uvw[:, 2:3]

    def pinhole(self) -> PinholeCamera:
        return PinholeCamera.from_pose(
            self.width, self.height, self.focal_length_px, self.xyz, self.rpy
        )

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def look_at(
    name: str, eye, target, focal_length_px: float, width: int = 300, height: int = 300
) -> PinholeCameraConfig:
    """A camera at ``eye`` (m) with its optical axis through ``target`` and rows horizontal."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rpy = RollPitchYaw(RotationMatrix(np.column_stack([x, y, z]))).vector()
    return PinholeCameraConfig(
        name, width, height, float(focal_length_px), [float(v) for v in eye],
        [float(v) for v in rpy],
    )  # fmt: skip


#: The default rig of each arm's work cell (models/README.md, "Cameras"). PUMA-560: 300 x 300
#: px, fx = fy = 700 px (vertical field of view 24.2 deg), both aimed at the fixation point
#: (0.12, -0.18, 1.26) m from 1.0 m height on the -x side, where the gripper's approach axis
#: points in all scenario poses; baseline 0.507 m, vergence 28 deg.
DEFAULT_RIGS: dict[str, tuple[PinholeCameraConfig, PinholeCameraConfig]] = {
    "puma560": (
        PinholeCameraConfig("left", 300, 300, 700.0, [-0.88, -0.18, 1.0], [-1.3164, 0, -1.5708]),
        PinholeCameraConfig("right", 300, 300, 700.0, [-0.75, -0.67, 1.0], [-1.3161, 0, -1.0579]),
    ),
    # UR5e (models/README.md, "UR5e cameras"): 300 x 300 px, fx = fy = 620 px (vertical field
    # of view 27.2 deg), 0.554 m high, both 1.035 m from the LEDs' centre over the task
    # (0.397, 0.231, 0.313) m, in front of the arm and turned 23 deg towards +y, looking down
    # 16-17 deg; baseline 0.417 m, vergence 22 deg; the left one on the -y side (image x =
    # world +y). The gripper faces them at both ends of the task, so the rendered images hide
    # no LED.
    "ur5e": (
        PinholeCameraConfig("left", 300, 300, 620.0, [1.386, 0.419, 0.554], [-1.8578, 0, 1.7589]),
        PinholeCameraConfig("right", 300, 300, 620.0, [1.225, 0.804, 0.554], [-1.8752, 0, 2.1582]),
    ),
}
#: The point the PUMA-560's default cameras look at (m, world).
PUMA560_FIXATION_POINT = (0.12, -0.18, 1.26)


def rig_cameras(
    robot: str, cameras: list[PinholeCameraConfig] | None
) -> tuple[PinholeCamera, PinholeCamera]:
    """(left, right) true cameras: the scenario's, or the arm's default rig when None."""
    specs = DEFAULT_RIGS[robot] if cameras is None else cameras
    left, right = (c.pinhole() for c in specs)
    return left, right
