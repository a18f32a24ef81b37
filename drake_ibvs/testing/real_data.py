"""Real stereo data with known motion, for the real-data benchmark and its tests only.

Nothing in the planner imports this module: the calibrated cameras and board poses here are
the ground truth the planner must never see; it gets pixels only.

OpenCV's stereo chessboard sample (`tests/data/stereo_chessboard_corners.json`, 13 poses of a
9 x 6-corner board seen by a fixed rig): the truth is OpenCV's calibration of the rig from all
its images (`cv2.calibrateCamera` per camera, then `cv2.stereoCalibrateExtended` with the
intrinsics fixed), with its lens distortion. Six board corners are the gripper; pose i is the
initial pose and pose j the goal. The intermediate poses follow docs/design.md §2 (the knot point on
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
        """`(views + 1, 2, M, 2)` distorted pixels of the straight-path poses (docs/design.md §2).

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


# --------------------------------------------------------------------------- turntable

#: The file names of a turntable sequence in the Oxford VGG "dinosaur" format: one row per
#: track, x y per frame (-1 -1 where unseen), and a MATLAB file with the 3 x 4 cameras `P`.
TURNTABLE_TRACKS = "viff.xy"
TURNTABLE_CAMERAS = "dino_Ps.mat"
#: The protocol's turns, in frames (10 deg each on the dinosaur: 20 and 40 deg).
TURNTABLE_STEPS = (2, 4)
#: Every this-many-th start frame a; a window needs this many points in all four frames, and
#: at most TURNTABLE_MAX_POINTS of them (evenly spread over the tracks) are the gripper.
TURNTABLE_STRIDE = 2
TURNTABLE_MIN_POINTS = 19
TURNTABLE_MAX_POINTS = 40
#: How the gripper's tracks are picked when more than the maximum are seen in all four frames.
TURNTABLE_SELECTIONS = ("spread", "first", "last")


@dataclass(frozen=True)
class TurntableSequence:
    """Tracked points of a real turntable sequence and its known cameras.

    Attributes:
        tracks: `(T, F, 2)` pixels of T tracks in F frames, NaN where a track is unseen.
        cameras: `(F, 3, 4)` the sequence's projection matrices.
    """

    tracks: np.ndarray
    cameras: np.ndarray

    @property
    def seen(self) -> np.ndarray:
        """`(T, F)` whether each track is seen in each frame."""
        return ~np.isnan(self.tracks[..., 0])

    def pose(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """`(3, 3)` R and `(3,)` t of camera `frame` (P ~ K [R | t], RQ decomposition)."""
        P = self.cameras[frame]
        K, R = _rq(P[:, :3])
        t = np.linalg.solve(K, P[:, 3])
        if np.linalg.det(R) < 0:
            R, t = -R, -t
        return R, t

    def motion(self, start: int, step: int) -> tuple[np.ndarray, np.ndarray]:
        """The object's motion `(A, b)` in the world frame, X -> A X + b, that makes frame
        `start + step` see what frame `start` would see of the moved object."""
        R0, t0 = self.pose(start)
        R1, t1 = self.pose(start + step)
        return R0.T @ R1, R0.T @ (t1 - t0)

    def triangulate(self, track_ids: np.ndarray) -> np.ndarray:
        """`(M, 3)` world points of the tracks, from every frame that sees them (DLT)."""
        points = []
        for track in track_ids:
            frames = np.flatnonzero(self.seen[track])
            rows = []
            for f in frames:
                u, v = self.tracks[track, f]
                P = self.cameras[f]
                rows += [u * P[2] - P[0], v * P[2] - P[1]]
            X = np.linalg.svd(np.array(rows))[2][-1]
            points.append(X[:3] / X[3])
        return np.array(points).reshape(-1, 3)


def _rq(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M = K R with K upper triangular (positive diagonal) and R orthogonal."""
    from scipy.linalg import rq

    K, R = rq(M)
    signs = np.diag(np.sign(np.diag(K)))
    return K @ signs, signs @ R


def load_turntable(path: str | Path) -> TurntableSequence:
    """The sequence in folder `path` (:data:`TURNTABLE_TRACKS`, :data:`TURNTABLE_CAMERAS`)."""
    from scipy.io import loadmat

    path = Path(path)
    tracks_file, cameras_file = path / TURNTABLE_TRACKS, path / TURNTABLE_CAMERAS
    missing = [str(f) for f in (tracks_file, cameras_file) if not f.exists()]
    if missing:
        raise DrakeIbvsError(
            f"the turntable sequence is not at {path} (missing {', '.join(missing)}); "
            "download the Oxford VGG 'dinosaur' tracks and cameras (viff.xy, dino_Ps.mat, "
            "see benchmarks/data/dinosaur/README.md) and give their folder"
        )
    values = np.loadtxt(tracks_file, ndmin=2)
    cameras = np.array(
        [np.asarray(P, dtype=np.float64) for P in loadmat(cameras_file)["P"].reshape(-1)]
    )
    frames = len(cameras)
    if values.shape[1] != 2 * frames or cameras.shape[1:] != (3, 4):
        raise DrakeIbvsError(
            f"{tracks_file} has {values.shape[1]} columns, expected 2 per camera of "
            f"{cameras_file} ({frames} cameras of 3 x 4)"
        )
    tracks = values.reshape(len(values), frames, 2)
    tracks[(tracks < 0).any(axis=-1)] = np.nan
    return TurntableSequence(tracks=tracks, cameras=cameras)


def turntable_windows(
    sequence: TurntableSequence,
    steps: tuple[int, ...] = TURNTABLE_STEPS,
    stride: int = TURNTABLE_STRIDE,
    min_points: int = TURNTABLE_MIN_POINTS,
) -> list[tuple[int, int]]:
    """`(a, n)` windows: start frames a = 0, stride, ... with frames a+n+1 in the sequence and
    at least `min_points` tracks seen in every frame from a to a+n+1."""
    frames = sequence.cameras.shape[0]
    seen = sequence.seen
    windows = []
    for n in steps:
        for a in range(0, frames - n - 1, stride):
            if seen[:, a : a + n + 2].all(axis=1).sum() >= min_points:
                windows.append((a, n))
    return windows


@dataclass(frozen=True)
class TurntableWindow:
    """One planning problem of the turntable protocol and its truth.

    Attributes:
        initial, goal: `(2, M, 2)` the gripper tracks in frames (a, a+1) and (a+n, a+n+1).
        between: `(n - 1, 2, M, 2)` the gripper in frames (a+k, a+k+1), 0 < k < n: the
            object's intermediate turns, for use as extra poses.
        calibration: `(2, N, 2)` the other tracks seen in frames a and a+1.
        true_deg: the object's turn (deg) from the sequence's cameras.
        true_views: `(views + 1, 2, M, 2)` the straight-path poses (docs/design.md §2) projected by
            cameras a and a+1.
        track_ids: `(M,)` the gripper's tracks.
    """

    initial: np.ndarray
    goal: np.ndarray
    between: np.ndarray
    calibration: np.ndarray
    true_deg: float
    true_views: np.ndarray
    track_ids: np.ndarray


def turntable_window(
    sequence: TurntableSequence,
    start: int,
    step: int,
    views: int = 6,
    max_points: int = TURNTABLE_MAX_POINTS,
    selection: str = "spread",
) -> TurntableWindow:
    """Frames a = `start` and a+1 are the rig; the object turns by `step` frames.

    The gripper is the tracks seen in every frame from a to a+n+1 (the tracks are unbroken,
    so these are the tracks seen in a, a+1, a+n and a+n+1); when there are more than `max_points`
    (0: no limit), `selection` keeps `max_points` of them: "spread" evenly over the track
    numbers, "first" or "last" the lowest or highest numbered.
    """
    if selection not in TURNTABLE_SELECTIONS:
        raise DrakeIbvsError(f"unknown selection {selection!r}; one of {TURNTABLE_SELECTIONS}")
    a, n = start, step
    seen = sequence.seen
    gripper = np.flatnonzero(seen[:, a : a + n + 2].all(axis=1))
    if 0 < max_points < len(gripper):
        picks = {
            "spread": np.linspace(0, len(gripper) - 1, max_points).round().astype(int),
            "first": np.arange(max_points),
            "last": np.arange(len(gripper) - max_points, len(gripper)),
        }
        gripper = gripper[picks[selection]]
    others = np.setdiff1d(np.flatnonzero(seen[:, [a, a + 1]].all(axis=1)), gripper)
    tracks = sequence.tracks
    A, b = sequence.motion(a, n)
    X = sequence.triangulate(gripper)
    g0, gn = X[0], A @ X[0] + b
    rotvec = Rotation.from_matrix(A).as_rotvec()
    truth = []
    for k in range(views + 1):
        s = k / views
        Xk = Rotation.from_rotvec(s * rotvec).apply(X - g0) + g0 + s * (gn - g0)
        Xh = np.hstack([Xk, np.ones((len(Xk), 1))])
        truth.append([_project(sequence.cameras[f], Xh) for f in (a, a + 1)])
    return TurntableWindow(
        initial=np.stack([tracks[gripper, a], tracks[gripper, a + 1]]),
        goal=np.stack([tracks[gripper, a + n], tracks[gripper, a + n + 1]]),
        between=np.array(
            [[tracks[gripper, a + k], tracks[gripper, a + k + 1]] for k in range(1, n)]
        ).reshape(n - 1, 2, len(gripper), 2),
        calibration=np.stack([tracks[others, a], tracks[others, a + 1]]),
        true_deg=float(np.rad2deg(np.linalg.norm(rotvec))),
        true_views=np.array(truth),
        track_ids=gripper,
    )


def _project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """`(M, 2)` pixels of `(M, 4)` homogeneous points through the 3 x 4 camera P."""
    x = X @ P.T
    return x[:, :2] / x[:, 2:]
