"""The six-joint arms a station can carry, each described by its standard DH table.

A URDF body frame always lies on its joint's axis, so the body frame of ``linkI`` is the
*modified-DH* frame derived from the standard table (standard DH frame I-1 turned by q_I and
moved d_I along its z axis); the standard DH frame I is ``linkI`` * Tx(a_I) Rx(alpha_I), added
as the fixed frame ``dhI`` (:func:`drake_ibvs.station.robot.add_robot`). ``models/README.md``
documents every number of the model files.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station import ur5e

__all__ = ["ARMS", "PUMA560", "UR5E", "Arm", "arm_named", "dh_transform"]


@dataclasses.dataclass(frozen=True)
class Arm:
    """A six-joint arm: its model file and its kinematics (standard DH, offsets zero).

    Attributes:
        name: the scenario's ``robot`` key.
        urdf: the model file in ``drake_ibvs.models``.
        dh_a, dh_d, dh_alpha: (6,) the standard DH table, T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i)
            Rx(alpha_i) (m, m, rad).
        joint_limits: (6, 2) rad, the limits written in the URDF.
        base_link, flange_link: the URDF links welded to the world and to the gripper.
        workcell: the static work cell (``workcell.sdf``) is laid out around this arm.
        keep_position_limits: the plant enforces the URDF's joint limits (see
            :func:`drake_ibvs.station.robot.add_robot`).
    """

    name: str
    urdf: str
    dh_a: tuple[float, ...]
    dh_d: tuple[float, ...]
    dh_alpha: tuple[float, ...]
    joint_limits: tuple[tuple[float, float], ...]
    base_link: str = "base_link"
    flange_link: str = "link6"
    workcell: bool = False
    keep_position_limits: bool = True

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"joint{i}" for i in range(1, 7))

    @property
    def link_names(self) -> tuple[str, ...]:
        return tuple(f"link{i}" for i in range(1, 7))

    def joints_outside_limits(self, q: Sequence[float]) -> list[int]:
        """The joints (0-based) of q (6,) rad outside ``joint_limits`` at every whole turn: a
        revolute joint at q_i + 2 pi k shows the same pose, so only a joint with no such angle
        inside its limits is outside."""
        q = np.asarray(q, dtype=float).reshape(6, 1)
        limits = np.asarray(self.joint_limits, dtype=float)
        turns = np.arange(-3, 4) * 2.0 * np.pi  # the PUMA's +-266 deg spans less than 3 turns
        angles = q + turns  # (6, 7)
        inside = (angles >= limits[:, :1]) & (angles <= limits[:, 1:])
        return [int(j) for j in np.flatnonzero(~inside.any(axis=1))]

    def forward_kinematics(self, q: Sequence[float], n: int = 6) -> np.ndarray:
        """(4, 4) pose of standard DH frame ``n`` (6: the flange) in the base frame (= world)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise ValueError(f"q must have 6 joint angles, got shape {q.shape}")
        T = np.eye(4)
        for i in range(n):
            T = T @ dh_transform(self.dh_a[i], self.dh_d[i], self.dh_alpha[i], q[i])
        return T


def dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) (4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


#: Unimation PUMA-560: Corke & Armstrong-Helouvry (ICRA 1994), as in Corke's Robotics Toolbox;
#: the real joint ranges (Wang & Chen 1991).
PUMA560 = Arm(
    name="puma560",
    urdf="puma560.urdf",
    dh_a=(0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
    dh_d=(0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0),
    dh_alpha=(np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0),
    joint_limits=tuple(
        (float(lo), float(hi))
        for lo, hi in np.radians(
            [[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]]
        )
    ),
    # The paper's scenarios start at q5 = 111.6 deg, beyond the PUMA's +-100 deg.
    workcell=True,
    keep_position_limits=False,
)

#: Universal Robots UR5e: its published DH table; +-360 deg on every joint but the elbow,
#: which the forearm keeps within +-180 deg (models/README.md, "UR5e").
UR5E = Arm(
    name="ur5e",
    urdf=ur5e.UR5E_URDF,
    dh_a=tuple(float(v) for v in ur5e.UR5E_DH_A),
    dh_d=tuple(float(v) for v in ur5e.UR5E_DH_D),
    dh_alpha=tuple(float(v) for v in ur5e.UR5E_DH_ALPHA),
    joint_limits=tuple((float(lo), float(hi)) for lo, hi in ur5e.UR5E_JOINT_LIMITS),
)

#: The arms by the scenario's ``robot`` name.
ARMS: dict[str, Arm] = {arm.name: arm for arm in (PUMA560, UR5E)}


def arm_named(name: str) -> Arm:
    """The arm of a scenario's ``robot`` key."""
    try:
        return ARMS[name]
    except KeyError:
        raise DrakeIbvsError(f"robot must be one of {sorted(ARMS)}, got {name!r}.") from None
