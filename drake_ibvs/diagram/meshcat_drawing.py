"""Meshcat decorations of the work cell: the cameras, LED markers and the knot LED's paths.

Static drawings of ground truth, for display only; nothing here feeds the servo.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from drake_ibvs.vision.pinhole import PinholeCamera

__all__ = ["draw_cameras", "draw_knot_paths", "draw_points"]


def draw_cameras(
    meshcat: Meshcat,
    cameras: Sequence[PinholeCamera],
    prefix: str = "drake_ibvs/cameras",
    depth: float = 0.25,
) -> None:
    """Draw each camera as a small body, an axis triad and its viewing frustum (to ``depth`` m)."""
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
        corners_px = np.array(
            [
                [-0.5, -0.5],
                [cam.width - 0.5, -0.5],
                [cam.width - 0.5, cam.height - 0.5],
                [-0.5, cam.height - 0.5],
            ]
        )
        rays_C = (
            np.column_stack(
                [
                    (corners_px[:, 0] - cam.cx) / cam.fx,
                    (corners_px[:, 1] - cam.cy) / cam.fy,
                    np.ones(4),
                ]
            )
            * depth
        )
        corners_W = rays_C @ cam.X_WC[:3, :3].T + cam.X_WC[:3, 3]
        origin = np.repeat(cam.X_WC[:3, 3][:, None], 4, axis=1)
        start = np.hstack([origin, corners_W.T])
        end = np.hstack([corners_W.T, np.roll(corners_W, -1, axis=0).T])
        meshcat.SetLineSegments(f"{path}/frustum", start, end, 2.0, Rgba(0.1, 0.1, 0.1, 1.0))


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


def draw_knot_paths(
    meshcat: Meshcat, executed_W: np.ndarray | None, start_W: np.ndarray, goal_W: np.ndarray
) -> None:
    """The straight target segment of the knot LED and its executed path ((K, 3) m) as lines."""
    meshcat.SetLine(
        "drake_ibvs/knot/straight",
        np.column_stack([start_W, goal_W]),
        2.0,
        Rgba(0.1, 0.6, 0.1, 1),
    )
    if executed_W is not None and len(executed_W) >= 2:
        meshcat.SetLine(
            "drake_ibvs/knot/executed", np.asarray(executed_W).T.copy(), 2.0, Rgba(0.8, 0.1, 0.1, 1)
        )
