"""Random planning tasks with exact ground truth, for tests and benchmarks only.

Nothing in the planner imports this module: it knows the true cameras, the gripper geometry
and the motion, which the planner must never see (docs/design.md §1).

World frame: metres, the work volume is a ball of radius ``work_radius`` around
``StereoRig.work_centre`` (the origin by default). Two pinhole cameras about ``baseline`` apart
look at it from ``distance`` away; the focal length is chosen so that the whole ball projects
inside the ``width x height`` image with ``margin`` pixels to spare. Images follow
docs/design.md §5: origin top-left, u to the right, v down; an image array ``(2, M, 2)`` holds
the left then the right image of M points, each as (u, v).

Ground truth (docs/design.md §2): initial points X_i, goal X*_i = R X_i + t, R a rotation by theta
about the unit axis w. With G0 = X_knot, Gn = X*_knot, the intermediate poses are
X^(k)_i = R_k (X_i - G0) + G0 + (k/n)(Gn - G0), R_k the rotation by k theta / n about w
(``mode="knot"``). A pure rotation does not fix the plane at infinity, and the planner then
falls back to the screw itself (docs/design.md §6, "A pure rotation"): every point moves on its
arc about the true screw axis, X^(k)_i = R_k (X_i - c) + c + (k/n) (t . w) w with c a point on
the axis (``mode="screw"``). The two coincide when the knot point lies on the axis.

Calibration correspondences: the planner's ``calibration`` argument is a separate list of N
correspondences; it estimates F from them together with the 2M initial and goal gripper points.
The paper used 31 points for F and 5 gripper points, so paper-like tasks use N = 21
(21 + 2 * 5 = 31), the default here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any, Literal

import numpy as np

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.motion import rigid_motion

TaskKind = Literal["general", "pure_rotation", "pure_translation", "defective"]
TruthMode = Literal["knot", "screw"]
TASK_KINDS: tuple[str, ...] = ("general", "pure_rotation", "pure_translation", "defective")

__all__ = [
    "TASK_KINDS",
    "MeasuredImages",
    "PlanningTask",
    "StereoRig",
    "coplanarity_heights",
    "default_min_height_ratio",
    "look_at",
    "random_rig",
    "random_rotation",
    "random_task",
    "random_unit_vector",
    "rotation_matrix",
    "turntable_rig",
    "turntable_task",
]


# --------------------------------------------------------------------------- rotations


def rotation_matrix(axis: np.ndarray, angle: float | np.ndarray) -> np.ndarray:
    """Rodrigues' rotation by ``angle`` (rad) about ``axis``.

    Args:
        axis: (3,) rotation axis (normalised here).
        angle: scalar or (...) array of angles.

    Returns:
        (3, 3) for a scalar angle, else (..., 3, 3).
    """
    w = np.asarray(axis, dtype=float)
    w = w / np.linalg.norm(w)
    a = np.asarray(angle, dtype=float)
    wx = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    s = np.sin(a)[..., None, None]
    c = np.cos(a)[..., None, None]
    return np.eye(3) + s * wx + (1.0 - c) * (wx @ wx)


def random_unit_vector(rng: np.random.Generator) -> np.ndarray:
    """A direction uniform on the unit sphere, shape (3,)."""
    v = rng.normal(size=3)
    while np.linalg.norm(v) < 1e-9:  # pragma: no cover - probability zero
        v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation uniform on SO(3) (Haar measure), shape (3, 3)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def look_at(centre: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """World-to-camera rotation of a camera at ``centre`` whose optical axis hits ``target``.

    Camera frame: z forward, x right, y down (image v down). The world "down" used to level the
    camera is +y; ``roll`` (rad) then turns the camera about its optical axis.

    Returns:
        (3, 3) rotation R with x_cam = R (X - centre).
    """
    z = np.asarray(target, float) - np.asarray(centre, float)
    z /= np.linalg.norm(z)
    down = np.array([0.0, 1.0, 0.0])
    x = np.cross(down, z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(np.array([1.0, 0.0, 0.0]), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.stack([x, y, z])
    return rotation_matrix(np.array([0.0, 0.0, 1.0]), roll) @ rot


def _screw_axis_point(
    rotation: np.ndarray, axis: np.ndarray, translation: np.ndarray
) -> np.ndarray:
    """Point c on the screw axis of X -> R X + t closest to the origin, shape (3,).

    Solves (I - R) c = t - (t.w) w with c . w = 0; for R = I returns the origin.
    """
    w = axis / np.linalg.norm(axis)
    t_perp = translation - np.dot(translation, w) * w
    a = np.vstack([np.eye(3) - rotation, w[None, :]])
    b = np.concatenate([t_perp, [0.0]])
    c, *_ = np.linalg.lstsq(a, b, rcond=None)
    return c


def coplanarity_heights(points: np.ndarray) -> np.ndarray:
    """For every four of the points, the smallest distance of one of them to the others' plane.

    Args:
        points: (M, 3).

    Returns:
        (C,) heights, C = M choose 4 (empty for M < 4). "No four coplanar within 10 % of the
        gripper size" means ``heights.min() >= 0.1 * size``.
    """
    pts = np.asarray(points, float)
    if len(pts) < 4:
        return np.zeros(0)
    quads = pts[np.array(list(combinations(range(len(pts)), 4)))]  # (C, 4, 3)
    return coplanarity_heights_of_quads(quads)


# --------------------------------------------------------------------------- cameras


@dataclass(frozen=True)
class StereoRig:
    """Two true pinhole cameras; the planner never sees them.

    Attributes:
        left, right: (3, 4) camera matrices K [R | t] (world metres -> homogeneous pixels).
        width, height: image size in pixels.
        work_centre: (3,) centre of the work volume (world).
        work_radius: radius of the work volume ball (m); it projects inside both images.
    """

    left: np.ndarray
    right: np.ndarray
    width: int = 300
    height: int = 300
    work_centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    work_radius: float = 0.35

    @property
    def cameras(self) -> np.ndarray:
        """(2, 3, 4) left and right camera matrices."""
        return np.stack([self.left, self.right])

    @property
    def centres(self) -> np.ndarray:
        """(2, 3) optical centres (right null vectors of the camera matrices)."""
        out = []
        for p in (self.left, self.right):
            c = -np.linalg.solve(p[:, :3], p[:, 3])
            out.append(c)
        return np.stack(out)

    def homogeneous(self, points: np.ndarray) -> np.ndarray:
        """(2, ..., 3) homogeneous image points of world ``points`` (..., 3)."""
        x = np.asarray(points, float)
        return np.einsum("cij,...j->c...i", self.cameras[:, :, :3], x) + self.cameras[
            :, :, 3
        ].reshape((2,) + (1,) * (x.ndim - 1) + (3,))

    def project(self, points: np.ndarray) -> np.ndarray:
        """(2, ..., 2) pixels (u, v) of world ``points`` (..., 3) in the left and right image."""
        h = self.homogeneous(points)
        return h[..., :2] / h[..., 2:3]

    def depths(self, points: np.ndarray) -> np.ndarray:
        """(2, ...) depths along each optical axis (positive = in front; K has K33 = 1)."""
        return self.homogeneous(points)[..., 2]

    def visible_mask(
        self, points: np.ndarray, margin: float = 10.0, min_depth: float = 0.1
    ) -> np.ndarray:
        """(...) bool: point in front of both cameras and ``margin`` px inside both images."""
        d = self.depths(points)
        uv = self.project(points)
        ok = (
            (d > min_depth)
            & (uv[..., 0] >= margin)
            & (uv[..., 0] <= self.width - margin)
            & (uv[..., 1] >= margin)
            & (uv[..., 1] <= self.height - margin)
        )
        return np.all(ok, axis=0)

    def visible(self, points: np.ndarray, margin: float = 10.0, min_depth: float = 0.1) -> bool:
        """True if all ``points`` (..., 3) are in front of both cameras and ``margin`` px inside."""
        return bool(np.all(self.visible_mask(points, margin, min_depth)))


def random_rig(
    rng: np.random.Generator,
    baseline: float = 0.4,
    distance: float = 1.0,
    work_radius: float = 0.35,
    width: int = 300,
    height: int = 300,
    margin: float = 10.0,
    focal_jitter: float = 0.05,
    aspect_jitter: float = 0.02,
    principal_jitter: float = 5.0,
    skew_jitter: float = 0.5,
    position_jitter: float = 0.03,
    target_jitter: float = 0.02,
    roll_deg: float = 3.0,
) -> StereoRig:
    """Two cameras ~``baseline`` m apart, both looking at a work volume ~``distance`` m away.

    Camera centres at (-/+ baseline/2, 0, -distance) (plus ``position_jitter`` per axis), optical
    axes aimed at the origin (plus ``target_jitter``), rolled by up to ``roll_deg``. The nominal
    focal length f0 = 0.95 (min(width, height)/2 - margin) / tan(asin(work_radius / D)), D the
    distance from camera to work centre, makes the ball of radius ``work_radius`` (the gripper
    sweeping up to ~0.5 m) project inside the image with ``margin`` px to spare; with the
    defaults f0 ~ 360 px, an 8 cm gripper is ~30 px wide at 1 m. Intrinsics vary slightly per
    camera (uncalibrated rig): fx = f0 (1 +/- focal_jitter), fy = fx (1 +/- aspect_jitter),
    principal point centre +/- principal_jitter px, skew +/- skew_jitter px.
    """
    centres_nominal = np.array([[-baseline / 2, 0.0, -distance], [baseline / 2, 0.0, -distance]])
    d_centre = float(np.hypot(distance, baseline / 2))
    if work_radius >= d_centre:
        raise DrakeIbvsError("work_radius must be smaller than the camera distance")
    f0 = 0.95 * (min(width, height) / 2 - margin) / np.tan(np.arcsin(work_radius / d_centre))
    cams = []
    for centre in centres_nominal:
        c = centre + rng.uniform(-position_jitter, position_jitter, 3)
        target = rng.uniform(-target_jitter, target_jitter, 3)
        rot = look_at(c, target, np.deg2rad(rng.uniform(-roll_deg, roll_deg)))
        fx = f0 * (1 + rng.uniform(-focal_jitter, focal_jitter))
        fy = fx * (1 + rng.uniform(-aspect_jitter, aspect_jitter))
        k = np.array(
            [
                [
                    fx,
                    rng.uniform(-skew_jitter, skew_jitter),
                    width / 2 + rng.uniform(-1, 1) * principal_jitter,
                ],
                [0.0, fy, height / 2 + rng.uniform(-1, 1) * principal_jitter],
                [0.0, 0.0, 1.0],
            ]
        )
        cams.append(k @ np.hstack([rot, (-rot @ c)[:, None]]))
    return StereoRig(cams[0], cams[1], width, height, np.zeros(3), work_radius)


# --------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class MeasuredImages:
    """Measured (noisy, rounded) images of a task, shapes as in :class:`PlanningTask`."""

    initial: np.ndarray
    goal: np.ndarray
    calibration: np.ndarray
    extra_poses: np.ndarray

    def plan_arguments(self, views: int = 6, knot_index: int = 0) -> dict[str, Any]:
        """Keyword arguments for ``plan_trajectory`` (without ``method``)."""
        return {
            "initial": self.initial,
            "goal": self.goal,
            "calibration": self.calibration if len(self.calibration[0]) else None,
            "extra_poses": tuple(self.extra_poses),
            "views": views,
            "knot_index": knot_index,
        }


def _pair_json(image: np.ndarray) -> dict[str, list[list[float]]]:
    """(2, P, 2) -> {"left": [[u, v], ...], "right": [...]}, ints where integral."""

    def conv(a: np.ndarray) -> list[list[float]]:
        if np.all(a == np.round(a)):
            return np.round(a).astype(int).tolist()
        return a.tolist()

    return {"left": conv(image[0]), "right": conv(image[1])}


@dataclass(frozen=True)
class PlanningTask:
    """A planning task with exact ground truth.

    Attributes:
        rig: the true cameras.
        points_initial, points_goal: (M, 3) gripper points (world, m); goal = R initial + t.
        axis: (3,) unit rotation axis w (for a pure translation: the translation direction).
        angle: rotation angle theta (rad), 0 for a pure translation.
        translation: (3,) t of X* = R X + t (world).
        points_extra: (K, M, 3) gripper points at K extra (exploratory) poses.
        calibration_points: (N, 3) 3-D points of the calibration correspondences.
        knot_index: index of the knot point.
        kind: the task kind it was generated as.
        initial, goal: (2, M, 2) noise-free images (left, right) of the gripper points.
        calibration: (2, N, 2) noise-free images of the calibration points.
        extra_poses: (K, 2, M, 2) noise-free images of the extra poses.
    """

    rig: StereoRig
    points_initial: np.ndarray
    points_goal: np.ndarray
    axis: np.ndarray
    angle: float
    translation: np.ndarray
    points_extra: np.ndarray
    calibration_points: np.ndarray
    knot_index: int
    kind: str
    initial: np.ndarray
    goal: np.ndarray
    calibration: np.ndarray
    extra_poses: np.ndarray

    # ---- derived ground truth

    @property
    def num_points(self) -> int:
        """M, the number of gripper points."""
        return len(self.points_initial)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) R of X* = R X + t."""
        return rotation_matrix(self.axis, self.angle)

    @property
    def true_rotation_angle(self) -> float:
        """The screw rotation angle theta in [0, pi] (rad)."""
        return float(self.angle)

    @property
    def knot_translation(self) -> np.ndarray:
        """(3,) Gn - G0, the displacement of the knot point."""
        return self.points_goal[self.knot_index] - self.points_initial[self.knot_index]

    @property
    def pitch_translation(self) -> float:
        """t . w, the translation along the screw axis (0 for a pure rotation)."""
        return float(np.dot(self.translation, self.axis))

    @property
    def screw_axis_point(self) -> np.ndarray:
        """(3,) a point on the true screw axis (for a pure translation: the origin)."""
        return _screw_axis_point(self.rotation, self.axis, self.translation)

    @property
    def is_pure_rotation(self) -> bool:
        """True if the motion is a rotation with no translation along the axis."""
        return self.angle > 0 and abs(self.pitch_translation) < 1e-12

    def with_extra_poses(self, count: int) -> PlanningTask:
        """The same task with only the first ``count`` extra poses."""
        if not 0 <= count <= len(self.points_extra):
            raise DrakeIbvsError(
                f"task has {len(self.points_extra)} extra poses, asked for {count}"
            )
        return replace(
            self, points_extra=self.points_extra[:count], extra_poses=self.extra_poses[:count]
        )

    def with_gripper(self, points: np.ndarray) -> PlanningTask:
        """The same rig and motions carrying the `(M, 3)` world `points` as the gripper (a
        gripper of another shape or size, moved to the goal and to every extra pose)."""
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 5:
            raise DrakeIbvsError(f"points must be (M, 3) with M >= 5, got {points.shape}")
        goal = points @ self.rotation.T + self.translation
        extra = np.zeros((len(self.points_extra), len(points), 3))
        for k, old in enumerate(self.points_extra):
            R, t = rigid_motion(self.points_initial, old)
            extra[k] = points @ R.T + t
        return replace(
            self,
            points_initial=points,
            points_goal=goal,
            points_extra=extra,
            initial=self.rig.project(points),
            goal=self.rig.project(goal),
            extra_poses=np.moveaxis(self.rig.project(extra), 0, 1) if len(extra) else extra[:, :0],
        )

    def true_points(self, views: int = 6, mode: TruthMode = "knot") -> np.ndarray:
        """(views+1, M, 3) 3-D gripper points of the ground-truth virtual grippers k = 0..n.

        ``mode="knot"``: docs/design.md §2 (rotation about the knot point, knot on a straight line).
        ``mode="screw"``: the screw interpolation (every point on its arc about the true axis,
        plus a uniform share of the axial translation), the planner's pure-rotation fallback.
        """
        if views < 1:
            raise DrakeIbvsError("views must be >= 1")
        s = np.arange(views + 1) / views  # (n+1,)
        rk = rotation_matrix(self.axis, s * self.angle)  # (n+1, 3, 3)
        if mode == "knot":
            g0 = self.points_initial[self.knot_index]
            centre = g0
            shift = s[:, None] * self.knot_translation[None, :]  # (n+1, 3)
        elif mode == "screw":
            centre = self.screw_axis_point
            if self.angle == 0:
                shift = s[:, None] * self.translation[None, :]
            else:
                shift = s[:, None] * (self.pitch_translation * self.axis)[None, :]
        else:
            raise DrakeIbvsError(f"unknown ground-truth mode {mode!r}; use 'knot' or 'screw'")
        rel = self.points_initial - centre  # (M, 3)
        pts = np.einsum("kij,mj->kmi", rk, rel) + centre + shift[:, None, :]
        pts[0] = self.points_initial
        pts[-1] = self.points_goal
        return pts

    def true_views(self, views: int = 6, mode: TruthMode = "knot") -> np.ndarray:
        """(views+1, 2, M, 2) ground-truth images of the virtual grippers (see true_points)."""
        return np.moveaxis(self.rig.project(self.true_points(views, mode)), 0, 1)

    def true_knot_points(self, views: int = 6, mode: TruthMode = "knot") -> np.ndarray:
        """(views+1, 2, 2) left/right pixel of the knot point per view."""
        return self.true_views(views, mode)[:, :, self.knot_index]

    def ground_truth_mode(self) -> TruthMode:
        """The ground truth the planner must reproduce for this task.

        "screw" for a pure rotation without extra poses (the plane at infinity is not fixed,
        docs/design.md §6), otherwise "knot".
        """
        return "screw" if self.is_pure_rotation and len(self.points_extra) == 0 else "knot"

    # ---- measurements

    def measure(
        self,
        noise_px: float = 0.0,
        rng: np.random.Generator | None = None,
        rounding: bool = True,
    ) -> MeasuredImages:
        """The images as the planner sees them: uniform noise in [-a, a], then integer pixels.

        ``noise_px = 0`` with ``rounding=True`` means rounding only; ``rounding=False`` and
        ``noise_px = 0`` gives the exact images. Noise is drawn in the order initial, goal,
        calibration, extra poses, so a task with fewer extra poses measured with the same seed
        sees the same noise on the other images. |measured - true| <= a + 0.5 (a with no rounding).
        """
        if noise_px < 0:
            raise DrakeIbvsError("noise_px must be >= 0")
        if noise_px > 0 and rng is None:
            raise DrakeIbvsError("noise_px > 0 needs an rng")
        out = []
        for img in (self.initial, self.goal, self.calibration, self.extra_poses):
            x = np.array(img, dtype=float, copy=True)
            if noise_px > 0:
                assert rng is not None
                x = x + rng.uniform(-noise_px, noise_px, size=x.shape)
            if rounding:
                x = np.round(x)
            out.append(x)
        return MeasuredImages(*out)

    def plan_arguments(
        self,
        noise_px: float = 0.0,
        rng: np.random.Generator | None = None,
        rounding: bool = False,
        views: int = 6,
    ) -> dict[str, Any]:
        """Keyword arguments for ``plan_trajectory`` (exact images by default)."""
        return self.measure(noise_px, rng, rounding).plan_arguments(views, self.knot_index)

    def to_plan_input(
        self,
        noise_px: float = 0.0,
        rng: np.random.Generator | None = None,
        views: int = 6,
        method: str | None = "bundle",
        rounding: bool = True,
    ) -> dict[str, Any]:
        """The task in the CLI JSON input format (plain lists, JSON-serialisable)."""
        m = self.measure(noise_px, rng, rounding)
        doc: dict[str, Any] = {
            "calibration": _pair_json(m.calibration),
            "initial": _pair_json(m.initial),
            "goal": _pair_json(m.goal),
            "extra_poses": [_pair_json(e) for e in m.extra_poses],
            "views": int(views),
            "knot_index": int(self.knot_index),
        }
        if method is not None:
            doc["method"] = method
        return doc

    def summary(self) -> dict[str, Any]:
        """Ground-truth facts as plain JSON types (for benchmark logs)."""
        return {
            "kind": self.kind,
            "num_points": self.num_points,
            "num_calibration": int(len(self.calibration_points)),
            "num_extra_poses": int(len(self.points_extra)),
            "rotation_deg": float(np.rad2deg(self.angle)),
            "knot_translation_mm": float(1000 * np.linalg.norm(self.knot_translation)),
            "axial_translation_mm": float(1000 * self.pitch_translation),
            "knot_index": int(self.knot_index),
        }


def _heights_with(points: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Coplanarity heights of every four made of three of ``points`` (P, 3) and ``new`` (3,)."""
    if len(points) < 3:
        return np.zeros(0)
    triples = points[np.array(list(combinations(range(len(points)), 3)))]  # (C, 3, 3)
    quads = np.concatenate([triples, np.broadcast_to(new, (len(triples), 1, 3))], axis=1)
    return coplanarity_heights_of_quads(quads)


def coplanarity_heights_of_quads(quads: np.ndarray) -> np.ndarray:
    """(C,) smallest point-to-plane-of-the-other-three distance of each quad (C, 4, 3)."""
    vol6 = np.abs(np.linalg.det(quads[:, 1:] - quads[:, :1]))  # (C,)
    faces = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
    tri = quads[:, faces]  # (C, 4, 3, 3)
    area2 = np.linalg.norm(
        np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0]), axis=-1
    )  # (C, 4)
    return (vol6[:, None] / np.maximum(area2, 1e-300)).min(axis=1)


def default_min_height_ratio(num_points: int) -> float:
    """0.1 for M <= 6; 0.1 (6/M)^4 beyond, where 10 % is geometrically out of reach."""
    return 0.1 * min(1.0, (6.0 / num_points) ** 4)


def _gripper_shape(
    rng: np.random.Generator, num_points: int, size: float, min_height_ratio: float, tries: int
) -> np.ndarray:
    """(M, 3) points in a cube of side ``size``, centred, no four within ratio*size of a plane.

    Built point by point (a candidate is kept if every new four passes), restarted if stuck.
    """
    tol = min_height_ratio * size
    for _ in range(max(tries // 40, 1)):
        pts = np.zeros((0, 3))
        for _ in range(200):
            if len(pts) == num_points:
                break
            cand = rng.uniform(-size / 2, size / 2, size=3)
            h = _heights_with(pts, cand)
            if h.size == 0 or h.min() >= tol:
                pts = np.vstack([pts, cand])
        if len(pts) == num_points:
            return pts - pts.mean(axis=0)
    raise DrakeIbvsError(
        f"could not draw {num_points} gripper points with no four within "
        f"{min_height_ratio:.1%} of the size of coplanar; lower min_height_ratio"
    )


def _sample_in_ball(rng: np.random.Generator, radius: float, count: int) -> np.ndarray:
    """(count, 3) points uniform in a ball of ``radius`` around 0."""
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = radius * rng.uniform(0, 1, size=(count, 1)) ** (1 / 3)
    return d * r


def _knot_direction(rng: np.random.Generator, axis: np.ndarray, kind: str) -> np.ndarray:
    """Unit direction of the knot translation for the task kind."""
    if kind == "pure_rotation":
        d = random_unit_vector(rng)
        d -= np.dot(d, axis) * axis
        return d / np.linalg.norm(d)
    if kind == "defective":
        while True:
            d = random_unit_vector(rng)
            if abs(np.dot(d, axis)) >= 0.5:
                return d
    return random_unit_vector(rng)


def random_task(
    rng: np.random.Generator,
    num_points: int = 5,
    gripper_size: float = 0.08,
    rotation_deg: tuple[float, float] = (40.0, 170.0),
    translation_mm: tuple[float, float] = (300.0, 500.0),
    num_calibration: int = 21,
    num_extra_poses: int = 0,
    extra_pose_rotation_deg: tuple[float, float] = (15.0, 60.0),
    kind: TaskKind = "general",
    knot_index: int = 0,
    rig: StereoRig | None = None,
    views: int = 6,
    margin: float = 10.0,
    min_height_ratio: float | None = None,
    calibration_source: Literal["static", "gripper"] = "static",
    max_tries: int = 2000,
) -> PlanningTask:
    """A random task with exact ground truth; resamples until everything is in view.

    Args:
        rng: the random generator (the task is a pure function of its state).
        num_points: M gripper points, drawn in a cube of side ``gripper_size`` (m), no four
            within ``min_height_ratio * gripper_size`` of coplanar (default 0.1 for M <= 6,
            see :func:`default_min_height_ratio`).
        rotation_deg: range of theta (uniform); ignored for ``kind="pure_translation"``.
        translation_mm: range of |Gn - G0|, the knot point's displacement (uniform; the
            paper's "distance between two positions").
        num_calibration: N calibration correspondences (21 -> 31 points for F with M = 5).
        num_extra_poses: K extra rigid poses of the gripper (exploratory motions), each
            rotated by ``extra_pose_rotation_deg`` (uniform) about a random axis from the
            initial orientation, the knot point anywhere in the work volume.
        kind: "general" (random axis, random translation direction: a screw with generically
            nonzero pitch), "defective" (|cos(translation, axis)| >= 0.5: eigenvalue 1 is
            surely defective), "pure_rotation" (translation perpendicular to the axis: a
            plain rotation about an axis parallel to w, zero pitch) or "pure_translation"
            (theta = 0).
        knot_index: index of the knot point.
        rig: the cameras (default: ``random_rig(rng)``).
        views: n; all ground-truth views k = 0..n (knot mode; for pure rotations also the
            screw mode) are kept ``margin`` px inside both images and in front of the cameras.
        calibration_source: "static" points uniform in the work volume, or "gripper" points
            at random other poses of the gripper.
        max_tries: resampling budget per item.

    Raises:
        DrakeIbvsError: bad arguments, or no motion fits in view within ``max_tries``.
    """
    if kind not in TASK_KINDS:
        raise DrakeIbvsError(f"unknown task kind {kind!r}; use one of {TASK_KINDS}")
    if num_points < 1 or not 0 <= knot_index < num_points:
        raise DrakeIbvsError("need num_points >= 1 and 0 <= knot_index < num_points")
    if num_calibration < 0 or num_extra_poses < 0:
        raise DrakeIbvsError("num_calibration and num_extra_poses must be >= 0")
    if rotation_deg[0] > rotation_deg[1] or translation_mm[0] > translation_mm[1]:
        raise DrakeIbvsError("ranges must be (low, high) with low <= high")
    if not (0 <= rotation_deg[0] and rotation_deg[1] <= 180):
        raise DrakeIbvsError("rotation_deg must lie in [0, 180]")
    if kind == "pure_rotation" and rotation_deg[1] <= 0:
        raise DrakeIbvsError("a pure rotation needs a positive rotation angle")
    if kind == "pure_translation" and translation_mm[1] <= 0:
        raise DrakeIbvsError("a pure translation needs a positive translation")
    rig = random_rig(rng) if rig is None else rig
    if min_height_ratio is None:
        min_height_ratio = default_min_height_ratio(num_points)
    shape = _gripper_shape(rng, num_points, gripper_size, min_height_ratio, max_tries)
    radius_g = float(np.linalg.norm(shape, axis=1).max())
    centre = rig.work_centre

    task = None
    for _ in range(max_tries):
        if kind == "pure_translation":
            theta = 0.0
        else:
            theta = float(np.deg2rad(rng.uniform(*rotation_deg)))
            if kind == "pure_rotation" and theta == 0.0:
                continue
        w = random_unit_vector(rng)
        length = rng.uniform(*translation_mm) / 1000.0
        d = _knot_direction(rng, w, kind)
        if kind == "pure_translation":
            w = d
        r_mid = max(rig.work_radius - length / 2 - radius_g, 0.0)
        mid = centre + _sample_in_ball(rng, r_mid, 1)[0]
        g0 = mid - 0.5 * length * d
        gn = mid + 0.5 * length * d
        r0 = random_rotation(rng)
        local = shape @ r0.T
        x0 = local - local[knot_index] + g0
        rot = rotation_matrix(w, theta)
        xg = (x0 - g0) @ rot.T + gn
        translation = gn - rot @ g0
        candidate = PlanningTask(
            rig,
            x0,
            xg,
            w,
            theta,
            translation,
            np.zeros((0, num_points, 3)),
            np.zeros((0, 3)),
            knot_index,
            kind,
            rig.project(x0),
            rig.project(xg),
            np.zeros((2, 0, 2)),
            np.zeros((0, 2, num_points, 2)),
        )
        if kind == "pure_rotation":
            # exact zero pitch (the sampled direction is perpendicular to w up to rounding)
            candidate = replace(candidate, translation=translation - np.dot(translation, w) * w)
        if not rig.visible(candidate.true_points(views, "knot"), margin):
            continue
        if kind == "pure_rotation" and not rig.visible(
            candidate.true_points(views, "screw"), margin
        ):
            continue
        task = candidate
        break
    if task is None:
        raise DrakeIbvsError(
            f"no {kind} motion with rotation {rotation_deg} deg and translation "
            f"{translation_mm} mm keeps the gripper in view after {max_tries} tries; "
            "shrink the ranges"
        )

    extra = np.zeros((num_extra_poses, num_points, 3))
    for k in range(num_extra_poses):
        for _ in range(max_tries):
            ang = np.deg2rad(rng.uniform(*extra_pose_rotation_deg))
            rk = rotation_matrix(random_unit_vector(rng), ang)
            pos = centre + _sample_in_ball(rng, max(rig.work_radius - radius_g, 0.0), 1)[0]
            g0 = task.points_initial[knot_index]
            pts = (task.points_initial - g0) @ rk.T + pos
            if rig.visible(pts, margin):
                extra[k] = pts
                break
        else:
            raise DrakeIbvsError("could not place an extra pose in view; shrink the rotation range")

    if calibration_source == "static":
        calib = np.zeros((0, 3))
        for _ in range(max_tries):
            if len(calib) >= num_calibration:
                break
            cand = centre + _sample_in_ball(rng, rig.work_radius, 2 * num_calibration + 4)
            keep = rig.visible_mask(cand, margin)
            calib = np.vstack([calib, cand[keep]])
        calib = calib[:num_calibration]
    elif calibration_source == "gripper":
        poses = []
        while sum(len(p) for p in poses) < num_calibration:
            for _ in range(max_tries):
                rk = random_rotation(rng)
                pos = centre + _sample_in_ball(rng, max(rig.work_radius - radius_g, 0.0), 1)[0]
                pts = shape @ rk.T + pos
                if rig.visible(pts, margin):
                    poses.append(pts)
                    break
            else:
                raise DrakeIbvsError("could not place a calibration pose in view")
        calib = np.vstack(poses)[:num_calibration] if poses else np.zeros((0, 3))
    else:
        raise DrakeIbvsError(f"unknown calibration_source {calibration_source!r}")
    if len(calib) < num_calibration:
        raise DrakeIbvsError("could not place the calibration points in view")

    return replace(
        task,
        points_extra=extra,
        calibration_points=calib,
        calibration=rig.project(calib),
        extra_poses=np.moveaxis(rig.project(extra), 0, 1) if num_extra_poses else task.extra_poses,
    )


def turntable_rig(
    rng: np.random.Generator,
    turn_deg: tuple[float, float] = (10.0, 25.0),
    distance: float = 1.0,
    elevation_deg: tuple[float, float] = (10.0, 40.0),
    work_radius: float = 0.35,
    width: int = 300,
    height: int = 300,
    margin: float = 10.0,
    focal_jitter: float = 0.05,
    principal_jitter: float = 5.0,
    aspect: float = 1.0,
    skew: float = 0.0,
) -> StereoRig:
    """Two views of one camera that differ by a turn about the vertical axis through the work
    centre: the rig of two successive frames of a turntable sequence.

    The camera sits ``distance`` m from the work centre, ``elevation_deg`` above the horizontal
    plane (world "up" is -y), aimed at the centre; the right camera is the left one turned
    by ``turn_deg`` (uniform, either sense) about the axis (0, 1, 0) through the centre, so
    the rig's relative pose is a rotation about that axis. Both have the same intrinsics
    (one camera): fx = f0 (1 +/- focal_jitter), fy = ``aspect`` fx, skew ``skew`` fx
    (square pixels and no skew by default), principal point centre +/- principal_jitter
    px, f0 as in :func:`random_rig`.
    """
    f0 = 0.95 * (min(width, height) / 2 - margin) / np.tan(np.arcsin(work_radius / distance))
    fx = f0 * (1 + rng.uniform(-focal_jitter, focal_jitter))
    k = np.array(
        [
            [fx, skew * fx, width / 2 + rng.uniform(-1, 1) * principal_jitter],
            [0.0, aspect * fx, height / 2 + rng.uniform(-1, 1) * principal_jitter],
            [0.0, 0.0, 1.0],
        ]
    )
    axis = np.array([0.0, 1.0, 0.0])
    elevation = np.deg2rad(rng.uniform(*elevation_deg))
    azimuth = rng.uniform(0, 2 * np.pi)
    horizontal = np.cos(elevation) * np.array([np.sin(azimuth), 0.0, np.cos(azimuth)])
    direction = horizontal + np.array([0.0, -np.sin(elevation), 0.0])
    centre_left = distance * direction
    rot_left = look_at(centre_left, np.zeros(3))
    turn = rotation_matrix(axis, np.deg2rad(rng.uniform(*turn_deg)) * rng.choice([-1.0, 1.0]))
    centre_right = turn @ centre_left
    rot_right = rot_left @ turn.T
    cams = [
        k @ np.hstack([rot, (-rot @ c)[:, None]])
        for rot, c in ((rot_left, centre_left), (rot_right, centre_right))
    ]
    return StereoRig(cams[0], cams[1], width, height, np.zeros(3), work_radius)


def turntable_task(
    rng: np.random.Generator,
    num_points: int | tuple[int, int] = (10, 40),
    object_size: float = 0.2,
    rotation_deg: tuple[float, float] = (20.0, 40.0),
    num_calibration: int = 60,
    num_extra_poses: int = 0,
    extra_pose_rotation_deg: tuple[float, float] = (5.0, 60.0),
    knot_index: int = 0,
    views: int = 6,
    margin: float = 10.0,
    max_tries: int = 2000,
    aspect: float = 1.0,
    skew: float = 0.0,
    principal_jitter: float = 5.0,
) -> PlanningTask:
    """An object on a turntable seen by :func:`turntable_rig`: a critical motion.

    Every motion (the goal and each extra pose) is a turn about the rig's own axis, the
    vertical line through the work centre, so all of them and the rig's relative pose are
    rotations about one axis: the metric upgrade is ambiguous from them (Sturm 1997;
    Hartley & Zisserman §19.8). The object's ``num_points`` points (a count, or a uniform
    (low, high) range) lie in a cube of side ``object_size`` (m) whose centre is within
    5 cm of the axis; the goal is the initial pose turned by ``rotation_deg`` (uniform,
    either sense), each extra pose by ``extra_pose_rotation_deg``. Calibration: static
    points uniform in the work volume. The task's kind is "turntable" and its motion a pure
    rotation (the ground truth of :meth:`PlanningTask.true_points` follows the arcs, "screw",
    without extra poses). ``aspect``, ``skew`` and ``principal_jitter`` shape the camera
    (:func:`turntable_rig`).
    """
    if isinstance(num_points, tuple):
        num_points = int(rng.integers(num_points[0], num_points[1] + 1))
    if num_points < 5 or not 0 <= knot_index < num_points:
        raise DrakeIbvsError("need num_points >= 5 and 0 <= knot_index < num_points")
    if not 0 < rotation_deg[0] <= rotation_deg[1] <= 180:
        raise DrakeIbvsError("rotation_deg must be (low, high) with 0 < low <= high <= 180")
    axis = np.array([0.0, 1.0, 0.0])
    for _ in range(max_tries):
        rig = turntable_rig(
            rng, margin=margin, aspect=aspect, skew=skew, principal_jitter=principal_jitter
        )
        offset = rng.uniform(-0.05, 0.05, 3)
        offset[1] = rng.uniform(-0.1, 0.1)
        points = rng.uniform(-object_size / 2, object_size / 2, (num_points, 3)) + offset
        angle = np.deg2rad(rng.uniform(*rotation_deg))
        rotation = rotation_matrix(axis, angle * rng.choice([-1.0, 1.0]))
        # a turn by -angle about +y is a turn by +angle about -y: keep the angle positive
        signed_axis = axis if np.allclose(rotation, rotation_matrix(axis, angle)) else -axis
        goal = points @ rotation.T
        extra = np.array(
            [
                points
                @ rotation_matrix(
                    axis, np.deg2rad(rng.uniform(*extra_pose_rotation_deg)) * rng.choice([-1, 1])
                ).T
                for _ in range(num_extra_poses)
            ]
        ).reshape(num_extra_poses, num_points, 3)
        task = PlanningTask(
            rig, points, goal, signed_axis, float(angle), np.zeros(3), extra, np.zeros((0, 3)),
            knot_index, "turntable", rig.project(points), rig.project(goal),
            np.zeros((2, 0, 2)), np.moveaxis(rig.project(extra), 0, 1),
        )  # fmt: skip
        if not (
            rig.visible(task.true_points(views, "screw"), margin)
            and rig.visible(task.true_points(views, "knot"), margin)
            and (not num_extra_poses or rig.visible(extra, margin))
        ):
            continue
        calibration = np.zeros((0, 3))
        while len(calibration) < num_calibration:
            candidates = _sample_in_ball(rng, rig.work_radius, 2 * num_calibration)
            calibration = np.vstack([calibration, candidates[rig.visible_mask(candidates, margin)]])
        calibration = calibration[:num_calibration]
        return replace(task, calibration_points=calibration, calibration=rig.project(calibration))
    raise DrakeIbvsError(f"no turntable task keeps the object in view after {max_tries} tries")
