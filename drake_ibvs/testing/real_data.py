"""Real stereo data with known motion, for the real-data benchmark and its tests only.

Nothing in the planner imports this module: the calibrated cameras and board poses here are
the ground truth the planner must never see; it gets pixels only.

OpenCV's stereo chessboard sample (`tests/data/stereo_chessboard_corners.json`, 13 poses of a
9 x 6-corner board seen by a fixed rig): the truth is OpenCV's calibration of the rig from all
its images (`cv2.calibrateCamera` per camera, then `cv2.stereoCalibrateExtended` with the
intrinsics fixed), with its lens distortion. Six board corners are the gripper; pose i is the
initial pose and pose j the goal. The intermediate poses follow DESIGN.md §2 (the knot point on
the straight line, the rotation R^(k/n)) and are projected through the calibrated cameras with
their distortion applied, since the measured pixels are distorted too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from drake_ibvs.errors import DrakeIbvsError

CHESSBOARD_CORNERS = (
    Path(__file__).resolve().parents[2] / "tests" / "data" / "stereo_chessboard_corners.json"
)
CHESSBOARD_PATTERN = (9, 6)
#: The file numbers (leftNN.jpg / rightNN.jpg) of the 13 poses, in the corner file's order.
CHESSBOARD_IMAGE_NUMBERS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)
#: The gripper: (column, row) of six inner corners, spread over the board with no three on a
#: line, so that the initial and goal images fix a plane homography well. Knot point first.
CHESSBOARD_GRIPPER_CELLS = ((0, 0), (8, 0), (8, 5), (0, 5), (3, 2), (6, 3))


def chessboard_gripper_indices(
    cells: tuple[tuple[int, int], ...] = CHESSBOARD_GRIPPER_CELLS,
    pattern: tuple[int, int] = CHESSBOARD_PATTERN,
) -> np.ndarray:
    """`(M,)` indices into OpenCV's corner order (columns fastest) of the gripper `cells`."""
    return np.array([row * pattern[0] + column for column, row in cells])


def load_chessboard_corners(
    path: str | Path = CHESSBOARD_CORNERS,
) -> tuple[np.ndarray, tuple[int, int]]:
    """`(K, 2, N, 2)` corners of the K stereo poses (left, right) and the `(width, height)`."""
    path = Path(path)
    if not path.exists():
        raise DrakeIbvsError(f"no chessboard corner file at {path}")
    document = json.loads(path.read_text())
    return np.asarray(document["corners"], dtype=np.float64), tuple(document["image_size"])


@dataclass(frozen=True)
class CalibratedRig:
    """OpenCV's calibration of a stereo rig and of the board poses it saw.

    Attributes:
        K: `(2, 3, 3)` camera matrices (left, right).
        distortion: `(2, 5)` OpenCV distortion coefficients (k1, k2, p1, p2, k3).
        R, T: `(3, 3)`, `(3,)` the right camera's pose: x_right = R x_left + T.
        board_R, board_t: `(K, 3, 3)`, `(K, 3)` board poses in the left camera frame:
            x_left = board_R[p] g + board_t[p] for a board point g.
        grid: `(N, 3)` the board points in board units (one square = 1).
        rms_px: the stereo calibration's RMS reprojection error.
    """

    K: np.ndarray
    distortion: np.ndarray
    R: np.ndarray
    T: np.ndarray
    board_R: np.ndarray
    board_t: np.ndarray
    grid: np.ndarray
    rms_px: float

    def project(self, points: np.ndarray) -> np.ndarray:
        """`(2, M, 2)` distorted pixels (left, right) of `(M, 3)` points in the left frame."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 1, 3)
        zero = np.zeros(3)
        left, _ = cv2.projectPoints(points, zero, zero, self.K[0], self.distortion[0])
        rvec, _ = cv2.Rodrigues(self.R)
        right, _ = cv2.projectPoints(points, rvec, self.T, self.K[1], self.distortion[1])
        return np.stack([left.reshape(-1, 2), right.reshape(-1, 2)])

    def board_points(self, pose: int, indices: np.ndarray) -> np.ndarray:
        """`(M, 3)` board points `indices` at `pose`, in the left camera frame."""
        return self.grid[indices] @ self.board_R[pose].T + self.board_t[pose]

    def rotation_deg(self, initial: int, goal: int) -> float:
        """The angle (deg) of the board's rotation from pose `initial` to pose `goal`."""
        relative = self.board_R[goal] @ self.board_R[initial].T
        return float(np.rad2deg(Rotation.from_matrix(relative).magnitude()))

    def true_views(
        self, initial: int, goal: int, indices: np.ndarray, views: int, knot: int = 0
    ) -> np.ndarray:
        """`(views + 1, 2, M, 2)` distorted pixels of the straight-path poses (DESIGN.md §2).

        X^(k) = R^(k/n) (X - G0) + G0 + (k/n)(Gn - G0), G the knot point `indices[knot]`.
        """
        start = self.board_points(initial, indices)
        end = self.board_points(goal, indices)
        relative = Rotation.from_matrix(self.board_R[goal] @ self.board_R[initial].T)
        g0, gn = start[knot], end[knot]
        out = []
        for k in range(views + 1):
            s = k / views
            turned = Rotation.from_rotvec(s * relative.as_rotvec()).apply(start - g0)
            out.append(self.project(turned + g0 + s * (gn - g0)))
        return np.array(out)


def calibrate_chessboard_rig(
    corners: np.ndarray,
    image_size: tuple[int, int],
    pattern: tuple[int, int] = CHESSBOARD_PATTERN,
) -> CalibratedRig:
    """OpenCV's calibration of the rig from all `(K, 2, N, 2)` corners (truth for evaluation).

    Each camera by `cv2.calibrateCamera`, then the rig by `cv2.stereoCalibrateExtended` with
    those intrinsics fixed, which also gives the board pose of every view in the left frame.
    """
    grid = np.zeros((pattern[0] * pattern[1], 3), np.float32)
    grid[:, :2] = np.mgrid[: pattern[0], : pattern[1]].T.reshape(-1, 2)
    objects = [grid] * len(corners)
    left = [c[0].astype(np.float32).reshape(-1, 1, 2) for c in corners]
    right = [c[1].astype(np.float32).reshape(-1, 1, 2) for c in corners]
    _, K1, d1, _, _ = cv2.calibrateCamera(objects, left, image_size, None, None)
    _, K2, d2, _, _ = cv2.calibrateCamera(objects, right, image_size, None, None)
    rms, K1, d1, K2, d2, R, T, _, _, rvecs, tvecs, _ = cv2.stereoCalibrateExtended(
        objects,
        left,
        right,
        K1,
        d1,
        K2,
        d2,
        image_size,
        None,
        None,
        flags=cv2.CALIB_FIX_INTRINSIC,
    )
    board_R = np.array([cv2.Rodrigues(np.asarray(r, np.float64))[0] for r in rvecs])
    board_t = np.array([np.asarray(t, np.float64).reshape(3) for t in tvecs])
    return CalibratedRig(
        K=np.array([K1, K2]),
        distortion=np.array([d1.reshape(-1)[:5], d2.reshape(-1)[:5]]),
        R=np.asarray(R, np.float64),
        T=np.asarray(T, np.float64).reshape(3),
        board_R=board_R,
        board_t=board_t,
        grid=grid.astype(np.float64),
        rms_px=float(rms),
    )


def chessboard_plan_arguments(
    corners: np.ndarray,
    initial: int,
    goal: int,
    extra: tuple[int, ...] = (),
    indices: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """`plan_trajectory`'s pixel inputs for the board moving from pose `initial` to `goal`.

    The gripper is the corners `indices` (default :data:`CHESSBOARD_GRIPPER_CELLS`) at
    `initial`, `goal` and the `extra` poses; `calibration` holds every other corner of all the
    views (the gripper corners of the poses it is given are left out, as the planner adds
    those to F itself).

    Returns `initial` and `goal` `(2, M, 2)`, `extra_poses` `(E, 2, M, 2)` and `calibration`
    `(2, N, 2)`.
    """
    indices = chessboard_gripper_indices() if indices is None else np.asarray(indices)
    used = {initial, goal, *extra}
    if len(used) != 2 + len(extra):
        raise DrakeIbvsError("initial, goal and extra poses must be different views")
    others = np.setdiff1d(np.arange(corners.shape[2]), indices)
    calibration = np.concatenate(
        [corners[p][:, others if p in used else slice(None)] for p in range(len(corners))],
        axis=1,
    )
    return {
        "initial": corners[initial][:, indices],
        "goal": corners[goal][:, indices],
        "extra_poses": corners[list(extra)][:, :, indices].reshape(len(extra), 2, len(indices), 2),
        "calibration": calibration,
    }
