"""Stereo LED feature extraction from rendered images, and Drake camera helpers.

Ports of :class:`StereoFeatureExtractor`
----------------------------------------
- inputs ``left_image``, ``right_image``: abstract ``ImageRgba8U``
  (``RgbdSensor.color_image_output_port()``).
- output ``features``: (4M,) ``[u_L1, v_L1, ..., u_LM, v_LM, u_R1, v_R1, ...]`` pixels
  (pixel-centre convention, sub-pixel), NaN where a colour was not found.
- output ``visibility``: (2M,) 1.0 / 0.0, left points then right points.

The images are evaluated only inside the periodic discrete update (offset 0, so at t = 0,
``period``, ...), so the renderer runs once per camera sample, not once per plant step.

Camera helpers
--------------
Drake's renderers (``RenderEngineVtk`` and ``RenderEngineGl`` alike, tested) render a point
at ``CameraInfo.intrinsic_matrix()`` projection minus half a pixel in the pixel-centre
convention (see :mod:`drake_ibvs.vision.pinhole`).
:func:`camera_info_from_pinhole` / :func:`pinhole_from_camera_info` apply that shift, and
:func:`make_rgbd_sensor` builds an ``RgbdSensor`` whose images agree with
:meth:`PinholeCamera.project` to a fraction of a pixel. The focal length of
``CameraInfo(width, height, fov_y)`` is ``height / (2 tan(fov_y / 2))``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pydrake.common.value import Value
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    FrameId,
    RenderCameraCore,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiscreteValues
from pydrake.systems.sensors import CameraInfo, ImageRgba8U, RgbdSensor

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem
from drake_ibvs.vision.blobs import detect_colored_blobs, reference_hues
from drake_ibvs.vision.pinhole import PinholeCamera

__all__ = [
    "StereoFeatureExtractor",
    "camera_info_from_pinhole",
    "make_rgbd_sensor",
    "pinhole_from_camera_info",
]


def camera_info_from_pinhole(camera: PinholeCamera) -> CameraInfo:
    """The ``CameraInfo`` with which Drake's renderers reproduce ``camera.project``
    (``center = (cx + 0.5, cy + 0.5)``)."""
    return CameraInfo(*camera.drake_intrinsics())


def pinhole_from_camera_info(info: CameraInfo, X_WC: RigidTransform | ArrayLike) -> PinholeCamera:
    """The :class:`PinholeCamera` that predicts what Drake renders with ``info``.

    Args:
        info: the render camera's intrinsics.
        X_WC: pose of the sensor frame in the world (``RigidTransform`` or (4, 4)); for an
            ``RgbdSensor`` on the world frame this is ``X_PB @ core.sensor_pose_in_camera_body()``.
    """
    X = X_WC.GetAsMatrix4() if isinstance(X_WC, RigidTransform) else np.asarray(X_WC)
    return PinholeCamera.from_drake_intrinsics(
        info.width(),
        info.height(),
        info.focal_x(),
        info.focal_y(),
        info.center_x(),
        info.center_y(),
        X,
    )


def make_rgbd_sensor(
    camera: PinholeCamera,
    parent_id: FrameId,
    renderer_name: str = "renderer",
    clipping: tuple[float, float] = (0.01, 10.0),
    X_WP: RigidTransform | None = None,
) -> RgbdSensor:
    """An ``RgbdSensor`` whose colour images agree with ``camera.project``.

    Args:
        camera: the camera; its ``X_WC`` is the sensor pose in the world.
        parent_id: frame the sensor is attached to (``scene_graph.world_frame_id()`` for a
            fixed camera).
        renderer_name: name given to ``SceneGraph.AddRenderer``.
        clipping: (near, far) clipping distances, metres; also the depth range.
        X_WP: pose of the parent frame in the world at which ``camera.X_WC`` holds
            (identity for the world frame).
    """
    near, far = clipping
    X_WC = RigidTransform(camera.X_WC)
    X_PB = X_WC if X_WP is None else X_WP.inverse() @ X_WC
    core = RenderCameraCore(
        renderer_name, camera_info_from_pinhole(camera), ClippingRange(near, far), RigidTransform()
    )
    return RgbdSensor(
        parent_id,
        X_PB,
        ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(near * 1.0001, far * 0.9999)),
    )


class StereoFeatureExtractor(NoWitnessLeafSystem):
    """Colour-blob LED centroids in a left and a right image, sampled periodically.

    Args:
        colors: (M, 3) LED colours, RGB in [0, 1], in feature order.
        period: sampling period, seconds (paper: 0.1).
        **detector_options: passed to :func:`drake_ibvs.vision.blobs.detect_colored_blobs`
            (``min_saturation``, ``min_value``, ``max_hue_distance``, ``min_area``,
            ``fill_holes``).
    """

    def __init__(
        self, colors: ArrayLike, period: float = 0.1, **detector_options: float | bool | None
    ) -> None:
        super().__init__()
        c = np.asarray(colors, dtype=float)
        reference_hues(c, detector_options.get("min_saturation", 0.5))  # validates colours
        if not (np.isfinite(period) and period > 0):
            raise DrakeIbvsError(f"period must be positive, got {period}.")
        unknown = set(detector_options) - {
            "min_saturation",
            "min_value",
            "max_hue_distance",
            "min_area",
            "fill_holes",
        }
        if unknown:
            raise DrakeIbvsError(f"unknown detector options {sorted(unknown)}.")
        self._colors = c
        self._options = dict(detector_options)
        m = c.shape[0]
        self._num_points = m
        self._left_port = self.DeclareAbstractInputPort("left_image", Value[ImageRgba8U]())
        self._right_port = self.DeclareAbstractInputPort("right_image", Value[ImageRgba8U]())
        self._features_index = self.DeclareDiscreteState(np.full(4 * m, np.nan))
        self._visibility_index = self.DeclareDiscreteState(np.zeros(2 * m))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("features", self._features_index)
        self.DeclareStateOutputPort("visibility", self._visibility_index)

    @property
    def num_points(self) -> int:
        """M, the number of LEDs."""
        return self._num_points

    def extract(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Features (4M,) and visibility (2M,) from two (H, W, 3|4) uint8 images."""
        uv_l, ok_l = detect_colored_blobs(left, self._colors, **self._options)
        uv_r, ok_r = detect_colored_blobs(right, self._colors, **self._options)
        features = np.concatenate([uv_l.reshape(-1), uv_r.reshape(-1)])
        visibility = np.concatenate([ok_l, ok_r]).astype(float)
        return features, visibility

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        left = self._left_port.Eval(context)
        right = self._right_port.Eval(context)
        features, visibility = self.extract(left.data, right.data)
        discrete_state.set_value(self._features_index, features)
        discrete_state.set_value(self._visibility_index, visibility)
