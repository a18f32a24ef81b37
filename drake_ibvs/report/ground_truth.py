"""The true intermediate poses of a task's straight path, and the images there (the report's
Table II). Ground truth from the arm's DH model and the true cameras: for evaluation only,
nothing of it reaches the planner, the estimator or the controller.

The straight path is :func:`~drake_ibvs.station.robot.straight_path_poses`, the one the
planner synthesises (docs/design.md §2).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.arms import Arm
from drake_ibvs.station.robot import led_positions_from_q, straight_path_poses
from drake_ibvs.vision.pinhole import CameraRig, PinholeCamera

__all__ = ["images_at", "path_joint_angles", "solve_ik", "straight_path_poses"]

#: Largest accepted IK residual: position (m) and rotation (rad).
IK_TOLERANCE = (1e-6, 1e-6)


def _pose_residual(arm: Arm, q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(6,) position error (m) and rotation error (rotation vector, rad) of the flange."""
    T = arm.forward_kinematics(q)
    rotation = Rotation.from_matrix(target[:3, :3].T @ T[:3, :3]).as_rotvec()
    return np.concatenate([T[:3, 3] - target[:3, 3], rotation])


def solve_ik(arm: Arm, target: np.ndarray, seed: Sequence[float]) -> np.ndarray:
    """(6,) joint angles that put the flange at ``target`` (4, 4), from ``seed`` (6,) rad.

    Raises:
        DrakeIbvsError: no solution within :data:`IK_TOLERANCE` from this seed.
    """
    solution = least_squares(
        lambda q: _pose_residual(arm, q, target), np.asarray(seed, dtype=float), xtol=1e-14
    )
    residual = _pose_residual(arm, solution.x, target)
    position, rotation = np.linalg.norm(residual[:3]), np.linalg.norm(residual[3:])
    if position > IK_TOLERANCE[0] or rotation > IK_TOLERANCE[1]:
        raise DrakeIbvsError(
            f"no joint angles reach the flange pose from the seed {np.round(seed, 3).tolist()}: "
            f"{1e3 * position:.3g} mm and {np.degrees(rotation):.3g} deg off."
        )
    return solution.x


def images_at(arm: Arm, cameras: Sequence[PinholeCamera], joint_angles: np.ndarray) -> np.ndarray:
    """(K, 2, M, 2) the true (noise-free) pixels of the LED centres at K joint vectors (K, 6)."""
    rig = CameraRig(cameras)
    return np.stack([rig.project(led_positions_from_q(q, arm))[0] for q in joint_angles])


def path_joint_angles(
    arm: Arm, initial_q: Sequence[float], goal_q: Sequence[float], views: int, knot_index: int
) -> np.ndarray:
    """(views + 1, 6) joint angles at the views k = 0..n of the straight path: IK of
    :func:`straight_path_poses`, each seeded from the previous one (from ``initial_q``)."""
    poses = straight_path_poses(arm, initial_q, goal_q, np.arange(views + 1) / views, knot_index)
    q = [np.asarray(initial_q, dtype=float)]
    for pose in poses[1:]:
        q.append(solve_ik(arm, pose, q[-1]))
    return np.stack(q)
