"""Meshcat decorations of the work cell: the cameras, LED markers and the knot LED's paths.

Static drawings of ground truth, for display only; nothing here feeds the servo.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from drake_ibvs.vision.pinhole import PinholeCamera

__all__ = [
    "draw_cameras",
    "draw_knot_paths",
    "draw_points",
    "draw_tube",
    "fixation_point",
    "frame_view",
    "frustum_corners",
    "view_work_cell",
]

#: Meshcat's default perspective camera: vertical field of view (degrees).
MESHCAT_FOV_DEG = 75.0
#: From where the initial view looks at the work cell (world, from the target towards the
#: eye): beside and behind the stereo rig, above it, so that the cameras, their frustums and
#: the gripper they look at are seen side by side.
DEFAULT_VIEW_DIRECTION = (0.25, -1.0, 0.35)
#: Pan-and-fit iterations of :func:`frame_view` (each pans exactly for the current depths).
PAN_STEPS = 10


def draw_cameras(
    meshcat: Meshcat,
    cameras: Sequence[PinholeCamera],
    prefix: str = "drake_ibvs/cameras",
    depth: float = 0.25,
    set_view: bool = True,
) -> None:
    """Draw each camera as a small body, an axis triad and its viewing frustum (to ``depth`` m).

    With ``set_view``, also point Meshcat's view at the rig and at what its cameras see
    (:func:`view_work_cell`), so that the live page and the replay open on the work cell.
    """
    names = ("left", "right")
    for i, cam in enumerate(cameras):
        path = f"{prefix}/{names[i] if i < 2 else i}"
        X_WC = RigidTransform(cam.X_WC)
        meshcat.SetObject(f"{path}/body", Box(0.05, 0.05, 0.07), Rgba(0.2, 0.2, 0.2, 1.0))
        meshcat.SetTransform(f"{path}/body", X_WC @ RigidTransform([0.0, 0.0, -0.035]))
        for axis, rgba in enumerate((Rgba(1, 0, 0, 1), Rgba(0, 1, 0, 1), Rgba(0, 0, 1, 1))):
            rotation = (
                RotationMatrix.MakeYRotation(np.pi / 2),
                RotationMatrix.MakeXRotation(-np.pi / 2),
                RotationMatrix(),
            )[axis]
            offset = np.zeros(3)
            offset[axis] = 0.05
            meshcat.SetObject(f"{path}/axis{axis}", Cylinder(0.004, 0.1), rgba)
            meshcat.SetTransform(f"{path}/axis{axis}", X_WC @ RigidTransform(rotation, offset))
        corners_W = frustum_corners(cam, depth)
        origin = np.repeat(cam.X_WC[:3, 3][:, None], 4, axis=1)
        start = np.hstack([origin, corners_W.T])
        end = np.hstack([corners_W.T, np.roll(corners_W, -1, axis=0).T])
        meshcat.SetLineSegments(f"{path}/frustum", start, end, 2.0, Rgba(0.1, 0.1, 0.1, 1.0))
    if set_view and len(cameras) > 0:
        view_work_cell(meshcat, cameras)


def frustum_corners(cam: PinholeCamera, depth: float) -> np.ndarray:
    """(4, 3) world points at ``depth`` m along the optical axis behind the image corners."""
    corners_px = np.array(
        [
            [-0.5, -0.5],
            [cam.width - 0.5, -0.5],
            [cam.width - 0.5, cam.height - 0.5],
            [-0.5, cam.height - 0.5],
        ]
    )
    rays_C = np.column_stack(
        [(corners_px[:, 0] - cam.cx) / cam.fx, (corners_px[:, 1] - cam.cy) / cam.fy, np.ones(4)]
    )
    return (depth * rays_C) @ cam.X_WC[:3, :3].T + cam.X_WC[:3, 3]


def view_work_cell(
    meshcat: Meshcat,
    cameras: Sequence[PinholeCamera],
    direction_W: Sequence[float] = DEFAULT_VIEW_DIRECTION,
    extent: float = 0.6,
) -> tuple[np.ndarray, np.ndarray]:
    """Point Meshcat's view at the cameras and the volume they see around their fixation point.

    The gripper stays in every image during a task, so the frustums' cross-sections at the
    fixation depth bound where it (and the knot LED's path) can be. Framing the central
    ``extent`` of those cross-sections (LEDs near the image borders leave the view soon) with
    the camera bodies shows the rig, the arm's hand and the paths together, the arm large.
    Meshcat's ground grid is hidden: the work cell has its own floor, and the grid beyond it
    only clutters the view.

    Returns:
        (eye, target), each (3,) m in the world frame (:func:`frame_view`).
    """
    fixation = fixation_point(cameras)
    points = [cam.X_WC[:3, 3] for cam in cameras]
    for cam in cameras:
        depth = float((fixation - cam.X_WC[:3, 3]) @ cam.X_WC[:3, 2])
        if depth > 0:
            corners = frustum_corners(cam, depth)
            points.extend(fixation + extent * (corners - corners.mean(axis=0)))
    meshcat.SetProperty("/Grid", "visible", False)
    return frame_view(meshcat, np.array(points), direction_W)


def fixation_point(cameras: Sequence[PinholeCamera], default_depth: float = 1.0) -> np.ndarray:
    """(3,) the world point nearest (least squares) to every camera's optical axis.

    With one camera, or parallel axes, the point ``default_depth`` m along the first axis.
    """
    origins = np.array([cam.X_WC[:3, 3] for cam in cameras])  # (N, 3)
    axes = np.array([cam.X_WC[:3, 2] for cam in cameras])  # (N, 3) unit optical axes
    # Sum over cameras of the projectors onto each axis' normal plane: (I - a a^T).
    normals = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]  # (N, 3, 3)
    A = normals.sum(axis=0)
    b = np.einsum("nij,nj->i", normals, origins)
    if len(cameras) < 2 or np.linalg.cond(A) > 1e8:
        return origins[0] + default_depth * axes[0]
    return np.linalg.solve(A, b)


def frame_view(
    meshcat: Meshcat,
    points_W: np.ndarray,
    direction_W: Sequence[float] = DEFAULT_VIEW_DIRECTION,
    target_W: Sequence[float] | None = None,
    fov_deg: float = MESHCAT_FOV_DEG,
    aspect: float = 1.5,
    margin: float = 1.15,
) -> tuple[np.ndarray, np.ndarray]:
    """Set Meshcat's camera to look from ``direction_W`` (target to eye) at ``points_W``
    ((N, 3) m, world), just far enough that every point is inside the vertical field of view
    ``fov_deg`` and a page ``aspect`` times wider than tall, with ``margin`` to spare (Meshcat
    fixes the vertical field of view; a wider page shows more at the sides).

    The target is ``target_W`` if given, else the point that centres the points in the view:
    starting from their mid-range along the view's axes, the view is panned (and the eye
    moved to keep the fit) until the extreme points, seen from the eye, are at opposite
    angles.

    Returns:
        (eye, target), each (3,) m in the world frame (Drake's z up, as ``SetCameraPose``).
    """
    points = np.atleast_2d(np.asarray(points_W, dtype=float))
    back = np.asarray(direction_W, dtype=float)
    back = back / np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right = right / np.linalg.norm(right)
    up = np.cross(back, right)
    axes = np.column_stack([right, up, back])  # world -> view coordinates, (3, 3)
    tan_half = np.tan(np.radians(fov_deg) / 2.0)
    half_extent = tan_half * np.array([aspect, 1.0])  # image-plane half size at unit depth
    view = points @ axes  # (N, 3)

    def fit(centre: np.ndarray) -> float:
        """The eye's distance from ``centre`` that just frames every point."""
        offsets = view - centre  # (N, 3): right, up, back
        lateral = np.max(np.abs(offsets[:, :2]) / half_extent * tan_half, axis=1)  # (N,)
        return max(float(np.max(offsets[:, 2] + margin * lateral / tan_half)), 0.1)

    if target_W is not None:
        centre = np.asarray(target_W, dtype=float) @ axes
    else:
        centre = 0.5 * (view.min(axis=0) + view.max(axis=0))
        for _ in range(PAN_STEPS):
            offsets = view - centre
            depth = fit(centre) - offsets[:, 2]  # (N,) in front of the eye
            slopes = offsets[:, :2] / depth[:, None]  # (N, 2) where they are seen
            for k in (0, 1):
                # Pan so that the two extreme points are seen at opposite angles.
                a, b = np.argmin(slopes[:, k]), np.argmax(slopes[:, k])
                x, z = offsets[:, k], depth
                centre[k] += (x[a] * z[b] + x[b] * z[a]) / (z[a] + z[b])
    distance = fit(centre)
    target = axes @ centre
    eye = target + distance * back
    meshcat.SetCameraPose(eye, target)
    return eye, target


def draw_points(
    meshcat: Meshcat,
    path: str,
    points_W: np.ndarray,
    colors: np.ndarray,
    radius: float = 0.009,
    alpha: float = 1.0,
) -> None:
    """Draw spheres (markers) at points (M, 3) with RGB colours (M, 3)."""
    for i, (p, c) in enumerate(zip(np.asarray(points_W), np.asarray(colors), strict=True)):
        meshcat.SetObject(f"{path}/{i}", Sphere(radius), Rgba(*c, alpha))
        meshcat.SetTransform(f"{path}/{i}", RigidTransform(p))


def draw_tube(
    meshcat: Meshcat,
    path: str,
    points_W: np.ndarray,
    rgba: Rgba,
    radius: float = 0.002,
    max_segments: int = 80,
) -> None:
    """Draw the polyline through ``points_W`` ((K, 3) m, K >= 2) as cylinders of ``radius``.

    A tube rather than a WebGL line, whose width browsers fix at one pixel. Long paths are
    thinned to at most ``max_segments`` segments (the first and last points kept).
    """
    points = np.asarray(points_W, dtype=float)
    if len(points) > max_segments + 1:
        points = points[np.round(np.linspace(0, len(points) - 1, max_segments + 1)).astype(int)]
    meshcat.Delete(path)
    for i, (a, b) in enumerate(zip(points[:-1], points[1:], strict=True)):
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            continue
        # Cylinder is along its z axis, centred: rotate z onto b - a, place at the midpoint.
        rotation = RotationMatrix.MakeFromOneVector((b - a) / length, 2)
        meshcat.SetObject(f"{path}/{i}", Cylinder(radius, length), rgba)
        meshcat.SetTransform(f"{path}/{i}", RigidTransform(rotation, 0.5 * (a + b)))


def draw_knot_paths(
    meshcat: Meshcat, executed_W: np.ndarray | None, start_W: np.ndarray, goal_W: np.ndarray
) -> None:
    """The straight target segment of the knot LED (green) and its executed path ((K, 3) m,
    red) as tubes, with small spheres at the segment's start and goal."""
    straight = np.vstack([start_W, goal_W])
    draw_tube(meshcat, "drake_ibvs/knot/straight", straight, Rgba(0.1, 0.6, 0.1, 1.0))
    for name, point in zip(("start", "goal"), straight, strict=True):
        meshcat.SetObject(f"drake_ibvs/knot/{name}", Sphere(0.005), Rgba(0.1, 0.6, 0.1, 1.0))
        meshcat.SetTransform(f"drake_ibvs/knot/{name}", RigidTransform(point))
    if executed_W is not None and len(executed_W) >= 2:
        draw_tube(meshcat, "drake_ibvs/knot/executed", executed_W, Rgba(0.85, 0.1, 0.1, 1.0), 0.003)
