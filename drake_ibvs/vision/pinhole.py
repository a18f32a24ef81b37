"""Pinhole camera model and the paper's stereo measurement model (pure numpy, no Drake).

Pixel convention
----------------
Image coordinates are in pixels, origin top-left, u to the right, v down. **Integer
coordinates are pixel centres**: pixel ``(col, row)`` covers ``[col - 0.5, col + 0.5) x
[row - 0.5, row + 0.5)``, so the image area is ``[-0.5, width - 0.5) x [-0.5, height - 0.5)``
and rounding a coordinate gives the pixel index. This is OpenCV's convention (``cv2.moments``
centroids, ``cv2.circle`` centres) and the one Drake's ``CameraInfo`` documents.

Agreement with Drake's renderer
-------------------------------
``RenderEngineVtk`` (and ``RenderEngineGl``) build the OpenGL projection from ``CameraInfo`` so
that a point lands at window coordinate ``fx x / z + center_x``, where OpenGL puts pixel
centres at half-integers.
In the pixel-centre convention above that is ``fx x / z + center_x - 0.5`` (measured: the
centroid of rendered blobs sits 0.50 px up-left of ``CameraInfo.intrinsic_matrix()``
projections). Hence the mapping used throughout this package::

    PinholeCamera.cx = CameraInfo.center_x() - 0.5
    PinholeCamera.cy = CameraInfo.center_y() - 0.5
    PinholeCamera.fx = CameraInfo.focal_x(),  fy = focal_y() = height / (2 tan(fov_y / 2))

``CameraInfo(width, height, fov_y)`` sets ``center = (width / 2 - 0.5, height / 2 - 0.5)``, so
its rendered optical axis is half a pixel up-left of the image centre (``cx = width/2 - 1``).
:meth:`PinholeCamera.from_pose` puts the axis at the true image centre,
``cx = (width - 1) / 2``, which Drake renders with ``center_x = width / 2``; use
:meth:`PinholeCamera.drake_intrinsics` (or
``drake_ibvs.systems.stereo_feature_extractor.camera_info_from_pinhole``) to build the matching
``CameraInfo``.

Camera frame C follows Drake's ``RgbdSensor``: z forward (optical axis), x right, y down.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["CameraRig", "PinholeCamera", "rpy_to_rotation", "stereo_measurement"]


def rpy_to_rotation(rpy: ArrayLike) -> np.ndarray:
    """Rotation matrix of Drake's ``RollPitchYaw``: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Args:
        rpy: (3,) roll, pitch, yaw in radians.

    Returns:
        (3, 3) rotation matrix.
    """
    r, p, y = np.asarray(rpy, dtype=float).reshape(3)
    cr, sr = np.cos(r), np.sin(r)
    cp, sp = np.cos(p), np.sin(p)
    cy, sy = np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """An ideal pinhole camera (no distortion) with its pose in the world.

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels, pixel-centre convention (see the module docstring).
        X_WC: (4, 4) homogeneous pose of the camera frame C (z forward, x right, y down) in
            the world frame W. Stored as a read-only float copy.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    X_WC: np.ndarray

    def __post_init__(self) -> None:
        if int(self.width) != self.width or int(self.height) != self.height:
            raise DrakeIbvsError(
                f"PinholeCamera: width and height must be integers, got {self.width}x{self.height}."
            )
        if self.width <= 0 or self.height <= 0:
            raise DrakeIbvsError(
                f"PinholeCamera: image size must be positive, got {self.width}x{self.height}."
            )
        if not (np.isfinite(self.fx) and np.isfinite(self.fy) and self.fx > 0 and self.fy > 0):
            raise DrakeIbvsError(
                f"PinholeCamera: focal lengths must be positive and finite, got fx={self.fx}, "
                f"fy={self.fy}."
            )
        if not (np.isfinite(self.cx) and np.isfinite(self.cy)):
            raise DrakeIbvsError("PinholeCamera: the principal point must be finite.")
        X = np.array(self.X_WC, dtype=float)
        if X.shape != (4, 4):
            raise DrakeIbvsError(f"PinholeCamera: X_WC must be a 4x4 matrix, got {X.shape}.")
        R = X[:3, :3]
        if (
            not np.all(np.isfinite(X))
            or not np.allclose(X[3], [0.0, 0.0, 0.0, 1.0])
            or not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
            or np.linalg.det(R) < 0
        ):
            raise DrakeIbvsError(
                "PinholeCamera: X_WC must be a rigid transform (orthonormal rotation with "
                "det +1, last row [0, 0, 0, 1]); pass RigidTransform.GetAsMatrix4()."
            )
        X.setflags(write=False)
        # The inverse pose, computed once: project() runs every camera period (the simulated
        # cameras, the field-of-view monitor), and rebuilding it per call was ~20 % of its cost.
        X_CW = np.eye(4)
        X_CW[:3, :3] = R.T
        X_CW[:3, 3] = -R.T @ X[:3, 3]
        X_CW.setflags(write=False)
        object.__setattr__(self, "_X_CW", X_CW)
        object.__setattr__(self, "_R_CW_T", np.ascontiguousarray(R))  # (R^T)^T for p @ R_CW^T
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "X_WC", X)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_pose(
        cls,
        width: int,
        height: int,
        focal_length_px: float,
        xyz: ArrayLike,
        rpy: ArrayLike,
    ) -> PinholeCamera:
        """A camera with square pixels and its optical axis through the image centre.

        ``cx = (width - 1) / 2``, ``cy = (height - 1) / 2`` (pixel-centre convention; Drake
        renders it with ``CameraInfo(width, height, f, f, width / 2, height / 2)``).

        Args:
            width, height: image size in pixels.
            focal_length_px: fx = fy in pixels; for a vertical field of view fov_y,
                ``height / (2 tan(fov_y / 2))``.
            xyz: (3,) position of the camera frame origin in the world, metres.
            rpy: (3,) orientation of C in W as Drake ``RollPitchYaw`` (radians).
        """
        X = np.eye(4)
        X[:3, :3] = rpy_to_rotation(rpy)
        X[:3, 3] = np.asarray(xyz, dtype=float).reshape(3)
        return cls(
            width, height, focal_length_px, focal_length_px, (width - 1) / 2, (height - 1) / 2, X
        )

    @classmethod
    def from_drake_intrinsics(
        cls,
        width: int,
        height: int,
        focal_x: float,
        focal_y: float,
        center_x: float,
        center_y: float,
        X_WC: ArrayLike,
    ) -> PinholeCamera:
        """The camera that projects exactly as Drake's renderer does for these ``CameraInfo``
        values (``cx = center_x - 0.5``, ``cy = center_y - 0.5``; see the module docstring).

        Args:
            width, height, focal_x, focal_y, center_x, center_y: ``CameraInfo`` values.
            X_WC: (4, 4) pose of the sensor frame in the world.
        """
        return cls(
            width, height, focal_x, focal_y, center_x - 0.5, center_y - 0.5, np.asarray(X_WC)
        )

    def drake_intrinsics(self) -> tuple[int, int, float, float, float, float]:
        """``(width, height, focal_x, focal_y, center_x, center_y)`` for
        ``CameraInfo(*camera.drake_intrinsics())`` so Drake renders what :meth:`project`
        predicts (inverse of :meth:`from_drake_intrinsics`)."""
        return (self.width, self.height, self.fx, self.fy, self.cx + 0.5, self.cy + 0.5)

    # ------------------------------------------------------------------ properties
    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def X_CW(self) -> np.ndarray:
        """(4, 4) pose of the world in the camera frame (inverse of ``X_WC``)."""
        return self._X_CW.copy()

    @property
    def projection_matrix(self) -> np.ndarray:
        """(3, 4) metric camera matrix ``P = K [R_CW | p_CW]`` (ground truth, for tests)."""
        return self.K @ self.X_CW[:3, :]

    # ------------------------------------------------------------------ projection
    def project(self, points_W: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Project world points into the image.

        Args:
            points_W: (M, 3) points in the world frame, metres (a single (3,) point is
                accepted and treated as M = 1).

        Returns:
            uv: (M, 2) pixels (pixel-centre convention); NaN for points with depth <= 0
                (at or behind the camera centre), whose projection is meaningless.
            depth: (M,) z coordinate in the camera frame, metres.
        """
        p_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
        p_C = p_W @ self._R_CW_T + self._X_CW[:3, 3]
        depth = p_C[:, 2]
        in_front = depth > 0
        if in_front.all():
            uv = np.empty((p_C.shape[0], 2))
            uv[:, 0] = self.fx * p_C[:, 0] / depth + self.cx
            uv[:, 1] = self.fy * p_C[:, 1] / depth + self.cy
            return uv, depth
        uv = np.full((p_C.shape[0], 2), np.nan)
        z = depth[in_front]
        uv[in_front, 0] = self.fx * p_C[in_front, 0] / z + self.cx
        uv[in_front, 1] = self.fy * p_C[in_front, 1] / z + self.cy
        return uv, depth

    def in_image(self, uv: ArrayLike) -> np.ndarray:
        """Whether each image point falls on a pixel of the sensor.

        Args:
            uv: (M, 2) pixels, as returned by :meth:`project` (NaN = behind the camera).

        Returns:
            (M,) bool: ``-0.5 <= u < width - 0.5`` and ``-0.5 <= v < height - 0.5`` (i.e. the
            rounded coordinates are a pixel index in ``[0, width) x [0, height)``); False for
            NaN, so points behind the camera are never in the image.
        """
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)


def stereo_measurement(
    cameras: Sequence[PinholeCamera],
    points_W: ArrayLike,
    noise_px: float,
    rng: np.random.Generator | None,
    round_to_pixels: bool = True,
    respect_bounds: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's camera model: pinhole projection, bounded uniform noise, integer pixels.

    For every camera and point: ``u = round(u_true + n_u)``, ``n_u ~ U[-a, a]`` (same for v).
    **Noise first, then rounding**: the noise models the detector's error on the continuous
    image, and the sensor can only report positions on its pixel grid, so the measurement is
    always an integer pixel; rounding first and adding real-valued noise would give
    non-integer pixels. The total error is therefore bounded by ``a + 0.5``.

    A point is seen when its true projection is on the sensor (:meth:`PinholeCamera.in_image`)
    and it is in front of the camera; a seen point's noisy measurement is clipped to the
    image (to ``[0, width - 1]`` after rounding), which never increases its error. Unseen
    points get NaN and visibility 0. With ``respect_bounds=False`` the image is unbounded
    (every point in front of the camera is seen, no clipping); points behind the camera are
    never seen. Noise is drawn for every point (seen or not, shape (N, M, 2) in camera, point,
    coordinate order) so the noise sequence does not depend on visibility.

    Args:
        cameras: N cameras (2 for the stereo rig: left, right).
        points_W: (M, 3) feature points in the world, metres.
        noise_px: bound a >= 0 of the uniform noise, pixels (the paper: 3).
        rng: generator for the noise; may be None when ``noise_px == 0``.
        round_to_pixels: round to integer pixels (the paper) or keep sub-pixel values.
        respect_bounds: points outside the image are not seen.

    Returns:
        features: (2 N M,) ``[u_L1, v_L1, ..., u_LM, v_LM, u_R1, v_R1, ...]`` pixels, NaN where
            not seen.
        visibility: (N M,) 1.0 seen / 0.0 not, camera by camera.
    """
    if not np.isfinite(noise_px) or noise_px < 0:
        raise DrakeIbvsError(f"stereo_measurement: noise_px must be >= 0, got {noise_px}.")
    if noise_px > 0 and rng is None:
        raise DrakeIbvsError("stereo_measurement: noise_px > 0 needs a numpy Generator rng.")
    rig = CameraRig(cameras)
    noise = None
    if noise_px > 0:
        m = np.asarray(points_W).reshape(-1, 3).shape[0]
        noise = rng.uniform(-noise_px, noise_px, size=(len(rig), m, 2))
    return rig.measure(points_W, noise, round_to_pixels, respect_bounds)


class CameraRig:
    """N cameras that measure together: :func:`stereo_measurement` with the cameras stacked.

    The rig stacks the cameras' poses and intrinsics once, so that one measurement of the rig
    is a handful of array operations on (N, M, ...) arrays whatever N (a simulated camera
    measures every period).

    Args:
        cameras: N >= 1 cameras (2 for the stereo rig: left, right).

    Raises:
        DrakeIbvsError: no camera, or one that is not a :class:`PinholeCamera`.
    """

    def __init__(self, cameras: Sequence[PinholeCamera]) -> None:
        cameras = tuple(cameras)
        if len(cameras) == 0:
            raise DrakeIbvsError("stereo_measurement: at least one camera is needed.")
        if not all(isinstance(cam, PinholeCamera) for cam in cameras):
            raise DrakeIbvsError("stereo_measurement: cameras must be PinholeCamera instances.")
        self.cameras = cameras
        self._R_CW_T = np.stack([cam._R_CW_T for cam in cameras])  # (N, 3, 3)
        self._p_CW = np.stack([cam._X_CW[:3, 3] for cam in cameras])[:, None, :]  # (N, 1, 3)
        self._focal = np.array([[cam.fx, cam.fy] for cam in cameras])[:, None, :]  # (N, 1, 2)
        self._centre = np.array([[cam.cx, cam.cy] for cam in cameras])[:, None, :]  # (N, 1, 2)
        self._size = np.array([[cam.width, cam.height] for cam in cameras], dtype=float)[
            :, None, :
        ]  # (N, 1, 2)

    def __len__(self) -> int:
        return len(self.cameras)

    def project(self, points_W: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`PinholeCamera.project` for every camera.

        Args:
            points_W: (M, 3) points in the world frame, metres.

        Returns:
            uv: (N, M, 2) pixels; NaN for points with depth <= 0.
            depth: (N, M) z in each camera frame, metres.
        """
        p_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
        p_C = p_W @ self._R_CW_T + self._p_CW  # (N, M, 3)
        depth = p_C[..., 2]
        in_front = depth > 0
        # Points at or behind a camera centre divide by NaN: NaN pixels, and no warning.
        divisor = depth if in_front.all() else np.where(in_front, depth, np.nan)
        uv = self._focal * p_C[..., :2] / divisor[..., None] + self._centre
        return uv, depth

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """:meth:`PinholeCamera.in_image` for every camera: uv (N, M, 2) -> (N, M) bool.

        With ``margin_px`` a point must also lie that far inside the border.
        """
        low, high = margin_px - 0.5, self._size - (0.5 + margin_px)
        return ((uv >= low) & (uv < high)).all(axis=-1)

    def measure(
        self,
        points_W: ArrayLike,
        noise: np.ndarray | None = None,
        round_to_pixels: bool = True,
        respect_bounds: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One measurement of the rig (:func:`stereo_measurement`) with the given noise.

        Args:
            points_W: (M, 3) feature points in the world, metres.
            noise: (N, M, 2) pixel noise added to the true projections, or None.
            round_to_pixels, respect_bounds: as :func:`stereo_measurement`.

        Returns:
            features (2 N M,) and visibility (N M,), as :func:`stereo_measurement`.
        """
        uv_true, depth = self.project(points_W)
        seen = self.in_image(uv_true) if respect_bounds else depth > 0
        uv = uv_true if noise is None else uv_true + noise
        if round_to_pixels:
            uv = np.rint(uv)
        if respect_bounds:
            lo, hi = (0.0, self._size - 1.0) if round_to_pixels else (-0.5, self._size - 0.5)
            uv = np.minimum(np.maximum(uv, lo), hi)  # = np.clip, without its overhead
        uv[~seen] = np.nan
        return uv.reshape(-1), seen.reshape(-1).astype(float)
