"""Stereo LED feature extraction from rendered images, and Drake camera helpers.

Ports of :class:`StereoFeatureExtractor`
----------------------------------------
- inputs ``left_image``, ``right_image``: abstract ``ImageRgba8U``
  (``RgbdSensor.color_image_output_port()``).
- output ``features``: (4M,) ``[u_L1, v_L1, ..., u_LM, v_LM, u_R1, v_R1, ...]`` pixels
  (pixel-centre convention, sub-pixel), NaN where a colour was not found.
- output ``visibility``: (2M,) 1.0 / 0.0, left points then right points.

The images are evaluated only inside the periodic discrete update (offset 0, so at t = 0,
``period``, ...), so the renderer runs once per camera sample, not once per plant step. The
extractor's memory (below) is discrete state too, packed in one vector
(:meth:`ExtractorMemory.pack`): with an unrestricted update the Simulator would apply it before
the discrete updates of the same instant, which would then see this sample instead of the last
one (the one-period latency the estimator's ``q_delay_periods=1`` expects).

Honest visibility
-----------------
Each image's blobs of each LED hue are judged by :func:`drake_ibvs.vision.blobs.select_led_blobs`
(``blob_rules``): an LED split by a link, cut (not round) or much smaller than its recent area
or than the other LEDs is *not seen*, rather than passed on as a biased centroid; of several
whole blobs of its hue the one where the LED just was is taken. What remains ambiguous, and
every LED seen in both images, then meets a stereo consistency rule: once the extractor knows
the epipolar geometry, the left and right blobs of an LED must lie within
``epipolar_tolerance_px`` of each other's epipolar lines (symmetric epipolar distance).
Exactly one pair passing resolves an ambiguity; a single pair failing marks the LED not seen in
both images (one of the two is something else, e.g. a reflection where the LED is hidden).

The fundamental matrix is estimated on line, from the LEDs alone (no calibration, no ground
truth): every frame in which each LED is a single whole blob in both images, and which differs
from the last frame kept by more than 2 px, adds its M correspondences (the last
``max_fundamental_points`` are kept); F is fitted (``estimate_fundamental``, normalised 8-point
then Sampson refinement; the correspondences are vetted already) once ``min_fundamental_points``
are known and again every 10 frames added, and used only if the median epipolar distance of its
own correspondences is below 1 px. A frame that fails the epipolar check of the F known is not
learnt from. Once ``max_fundamental_points`` are kept and fitted, learning stops: the rig is
fixed. The exploratory moves of the first 1.2 s give it 13 distinct frames (65
correspondences) of a rigid LED set in general poses.

``blob_rules=None`` restores the plain rule: the largest blob of each hue, no checks.

The extractor's verdict on each point of the last sample is in :meth:`memory` (``status``,
the ``BLOB_*`` codes of :mod:`drake_ibvs.vision.blobs` and ``BLOB_EPIPOLAR``).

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

from dataclasses import dataclass, replace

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
from drake_ibvs.geometry.epipolar import estimate_fundamental, symmetric_epipolar_distance
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem
from drake_ibvs.vision.blobs import (
    BLOB_OK,
    BlobRules,
    LedChoice,
    detect_colored_blobs,
    find_blob_candidates,
    reference_hues,
    select_led_blobs,
)
from drake_ibvs.vision.pinhole import PinholeCamera

__all__ = [
    "BLOB_EPIPOLAR",
    "ExtractorMemory",
    "StereoFeatureExtractor",
    "camera_info_from_pinhole",
    "make_rgbd_sensor",
    "pinhole_from_camera_info",
]


#: Status of an LED whose left and right blobs fail the epipolar check (after the codes of
#: :mod:`drake_ibvs.vision.blobs`).
BLOB_EPIPOLAR = 6
# Frames whose LEDs moved less than this (pixels, max over coordinates) add no correspondences.
_MIN_NEW_VIEW_PX = 2.0
# F is refitted after this many new frames.
_REFIT_FRAMES = 10
# F is used only if its own correspondences' median epipolar distance is below this (pixels).
_MAX_FIT_RESIDUAL_PX = 1.0


@dataclass(frozen=True)
class ExtractorMemory:
    """The extractor's abstract state (immutable; each sample stores a new one).

    Attributes:
        last_centroid: (2M, 2) the centroids accepted at the last sample, NaN where not seen.
        recent_area: (2M,) running mean of each LED's accepted blob areas (pixels), NaN
            before the first.
        left_points, right_points: (K, 2) the LED correspondences kept for F.
        last_view: (2M, 2) the last frame whose correspondences were kept, or None.
        fundamental: (3, 3) F with x_R^T F x_L = 0, or None (not yet known).
        frames_since_fit: frames added since F was last fitted.
        status: (2M,) the last sample's verdict per point (``BLOB_*`` codes).
    """

    last_centroid: np.ndarray
    recent_area: np.ndarray
    left_points: np.ndarray
    right_points: np.ndarray
    last_view: np.ndarray | None
    fundamental: np.ndarray | None
    frames_since_fit: int
    status: np.ndarray

    @staticmethod
    def packed_size(num_points: int, max_fundamental_points: int) -> int:
        """The length of :meth:`pack`'s vector."""
        return 12 * num_points + 11 + 4 * max_fundamental_points

    def pack(self, max_fundamental_points: int) -> np.ndarray:
        """This memory as one vector: last_centroid (4M), recent_area (2M), status (2M),
        last_view (4M, NaN: none), F (9, NaN: none), frames_since_fit, K, then K left and K
        right points (zero-padded to ``max_fundamental_points``)."""
        m2 = self.recent_area.size
        k = len(self.left_points)
        points = np.zeros((2, max_fundamental_points, 2))
        points[0, :k] = self.left_points
        points[1, :k] = self.right_points
        return np.concatenate(
            [
                self.last_centroid.ravel(),
                self.recent_area,
                self.status.astype(float),
                np.full(2 * m2, np.nan) if self.last_view is None else self.last_view.ravel(),
                np.full(9, np.nan) if self.fundamental is None else self.fundamental.ravel(),
                [self.frames_since_fit, k],
                points.ravel(),
            ]
        )

    @classmethod
    def unpack(
        cls, vector: np.ndarray, num_points: int, max_fundamental_points: int
    ) -> ExtractorMemory:
        """The inverse of :meth:`pack`."""
        m2 = 2 * num_points
        vector = np.asarray(vector)
        ends = np.cumsum([2 * m2, m2, m2, 2 * m2, 9, 2])
        last, area, status, view, F, counts = np.split(vector[: ends[-1]], ends[:-1])
        k = int(counts[1])
        points = vector[ends[-1] :].reshape(2, max_fundamental_points, 2)
        return cls(
            last.reshape(m2, 2).copy(),
            area.copy(),
            points[0, :k].copy(),
            points[1, :k].copy(),
            None if np.isnan(view[0]) else view.reshape(m2, 2).copy(),
            None if np.isnan(F[0]) else F.reshape(3, 3).copy(),
            int(counts[0]),
            status.astype(int),
        )

    @classmethod
    def empty(cls, num_points: int) -> ExtractorMemory:
        """The memory before the first sample, for M = ``num_points`` LEDs."""
        m = num_points
        return cls(
            np.full((2 * m, 2), np.nan),
            np.full(2 * m, np.nan),
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            None,
            None,
            0,
            np.zeros(2 * m, dtype=int),
        )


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
        blob_rules: when a blob is trusted as an LED (module docstring); None: the largest
            blob of each hue, unchecked.
        epipolar_tolerance_px: the stereo consistency bound (pixels, > 0).
        min_fundamental_points: correspondences needed before F is fitted (>= 8).
        max_fundamental_points: correspondences kept for F (>= min_fundamental_points).
        **detector_options: passed to :func:`drake_ibvs.vision.blobs.detect_colored_blobs`
            (``min_saturation``, ``min_value``, ``max_hue_distance``, ``min_area``,
            ``fill_holes``).
    """

    def __init__(
        self,
        colors: ArrayLike,
        period: float = 0.1,
        blob_rules: BlobRules | None = BlobRules(),  # noqa: B008 (frozen, immutable)
        epipolar_tolerance_px: float = 3.0,
        min_fundamental_points: int = 30,
        max_fundamental_points: int = 150,
        **detector_options: float | bool | None,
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
        if blob_rules is not None and not detector_options.get("fill_holes", True):
            raise DrakeIbvsError("blob_rules judge filled blobs; use fill_holes=True with them.")
        if not (np.isfinite(epipolar_tolerance_px) and epipolar_tolerance_px > 0.0):
            raise DrakeIbvsError(
                f"epipolar_tolerance_px must be > 0 (pixels), got {epipolar_tolerance_px}."
            )
        if int(min_fundamental_points) != min_fundamental_points or min_fundamental_points < 8:
            raise DrakeIbvsError(
                f"min_fundamental_points must be an integer >= 8, got {min_fundamental_points}."
            )
        if max_fundamental_points < min_fundamental_points:
            raise DrakeIbvsError(
                f"max_fundamental_points ({max_fundamental_points}) must be >= "
                f"min_fundamental_points ({min_fundamental_points})."
            )
        self._colors = c
        self._options = dict(detector_options)
        self._candidate_options = {k: v for k, v in self._options.items() if k != "fill_holes"}
        self._rules = blob_rules
        self._epipolar_tolerance = float(epipolar_tolerance_px)
        self._min_f_points = int(min_fundamental_points)
        self._max_f_points = int(max_fundamental_points)
        m = c.shape[0]
        self._num_points = m
        self._left_port = self.DeclareAbstractInputPort("left_image", Value[ImageRgba8U]())
        self._right_port = self.DeclareAbstractInputPort("right_image", Value[ImageRgba8U]())
        self._features_index = self.DeclareDiscreteState(np.full(4 * m, np.nan))
        self._visibility_index = self.DeclareDiscreteState(np.zeros(2 * m))
        self._memory_index = self.DeclareDiscreteState(
            ExtractorMemory.empty(m).pack(self._max_f_points)
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("features", self._features_index)
        self.DeclareStateOutputPort("visibility", self._visibility_index)

    @property
    def num_points(self) -> int:
        """M, the number of LEDs."""
        return self._num_points

    def memory(self, context: Context) -> ExtractorMemory:
        """The extractor's memory in ``context`` (its ``status`` says why an LED is not
        seen)."""
        vector = context.get_discrete_state(self._memory_index).get_value()
        return ExtractorMemory.unpack(vector, self._num_points, self._max_f_points)

    def extract(
        self, left: np.ndarray, right: np.ndarray, memory: ExtractorMemory | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Features (4M,) and visibility (2M,) from two (H, W, 3|4) uint8 images.

        Without ``memory`` the blobs are judged on these images alone (no tracking, no
        epipolar check).
        """
        return self.extract_with_memory(left, right, memory)[:2]

    def extract_with_memory(
        self, left: np.ndarray, right: np.ndarray, memory: ExtractorMemory | None = None
    ) -> tuple[np.ndarray, np.ndarray, ExtractorMemory]:
        """:meth:`extract`, and the memory after these images."""
        m = self._num_points
        if memory is None:
            memory = ExtractorMemory.empty(m)
        if self._rules is None:
            uv_l, ok_l = detect_colored_blobs(left, self._colors, **self._options)
            uv_r, ok_r = detect_colored_blobs(right, self._colors, **self._options)
            features = np.concatenate([uv_l.reshape(-1), uv_r.reshape(-1)])
            visibility = np.concatenate([ok_l, ok_r]).astype(float)
            return features, visibility, memory
        choices = []
        for image, points in ((left, slice(0, m)), (right, slice(m, 2 * m))):
            candidates = find_blob_candidates(image, self._colors, **self._candidate_options)
            choices.append(
                select_led_blobs(
                    candidates,
                    self._rules,
                    memory.recent_area[points],
                    memory.last_centroid[points],
                )
            )
        uv, status, areas = self._pair(choices[0], choices[1], memory.fundamental)
        seen = status == BLOB_OK
        uv[~seen] = np.nan
        features = uv.reshape(-1)
        visibility = seen.astype(float)
        recent = np.where(
            seen,
            np.where(np.isnan(memory.recent_area), areas, 0.5 * (memory.recent_area + areas)),
            memory.recent_area,
        )
        simple = all(c.status == BLOB_OK for side in choices for c in side)
        memory = replace(memory, last_centroid=uv.copy(), recent_area=recent, status=status)
        if simple and seen.all():
            memory = self._learn_epipolar_geometry(memory, uv[:m], uv[m:])
        return features, visibility, memory

    def _pair(
        self, left: list[LedChoice], right: list[LedChoice], F: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(2M, 2) centroids, (2M,) status and (2M,) areas after the stereo rule (module
        docstring)."""
        m = self._num_points
        uv = np.full((2 * m, 2), np.nan)
        status = np.array([c.status for c in left + right])
        areas = np.full(2 * m, np.nan)
        for k in range(m):
            options = [left[k].blobs, right[k].blobs]
            chosen: list = [None, None]
            for side in (0, 1):
                if status[k + side * m] == BLOB_OK:
                    chosen[side] = options[side][0]
            if F is not None and options[0] and options[1]:
                pairs = [(a, b) for a in options[0] for b in options[1]]
                distance = symmetric_epipolar_distance(
                    F,
                    np.array([a.centroid for a, _ in pairs]),
                    np.array([b.centroid for _, b in pairs]),
                )
                passing = np.flatnonzero(distance <= self._epipolar_tolerance)
                if passing.size == 1:
                    chosen = list(pairs[int(passing[0])])
                    status[[k, k + m]] = BLOB_OK
                elif passing.size == 0:
                    chosen = [None, None]
                    status[[k, k + m]] = BLOB_EPIPOLAR
            for side in (0, 1):
                blob = chosen[side]
                if blob is not None and status[k + side * m] == BLOB_OK:
                    uv[k + side * m] = blob.centroid
                    areas[k + side * m] = blob.area
        return uv, status, areas

    def _learn_epipolar_geometry(
        self, memory: ExtractorMemory, left: np.ndarray, right: np.ndarray
    ) -> ExtractorMemory:
        """Keep this frame's (M, 2) correspondences if it is new; refit F when due."""
        if memory.fundamental is not None and len(memory.left_points) >= self._max_f_points:
            if memory.frames_since_fit == 0:
                return memory  # fitted to a full set: the rig is fixed, nothing more to learn
        view = np.concatenate([left, right])
        if memory.last_view is not None and np.max(np.abs(view - memory.last_view)) < (
            _MIN_NEW_VIEW_PX
        ):
            return memory
        if memory.fundamental is not None:
            distance = symmetric_epipolar_distance(memory.fundamental, left, right)
            if np.any(distance > self._epipolar_tolerance):
                return memory  # inconsistent with what is known: not learnt from
        left_points = np.concatenate([memory.left_points, left])[-self._max_f_points :]
        right_points = np.concatenate([memory.right_points, right])[-self._max_f_points :]
        frames = memory.frames_since_fit + 1
        F = memory.fundamental
        due = F is None or frames >= _REFIT_FRAMES or len(left_points) >= self._max_f_points
        if len(left_points) >= self._min_f_points and due:
            frames = 0
            try:
                fitted = estimate_fundamental(left_points, right_points, method="8point")
            except DrakeIbvsError:
                fitted = None
            if fitted is not None:
                residual = symmetric_epipolar_distance(fitted, left_points, right_points)
                if float(np.median(residual)) < _MAX_FIT_RESIDUAL_PX:
                    F = fitted
        return replace(
            memory,
            left_points=left_points,
            right_points=right_points,
            last_view=view,
            fundamental=F,
            frames_since_fit=frames,
        )

    def sample_now(self, context: Context) -> None:
        """Take a sample in ``context`` now, as the periodic update does (for a system run
        alone with fixed input images)."""
        context.SetDiscreteState(self.EvalUniquePeriodicDiscreteUpdate(context))

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        left = self._left_port.Eval(context)
        right = self._right_port.Eval(context)
        if self._rules is None:
            features, visibility = self.extract(left.data, right.data)
        else:
            features, visibility, memory = self.extract_with_memory(
                left.data, right.data, self.memory(context)
            )
            discrete_state.set_value(self._memory_index, memory.pack(self._max_f_points))
        discrete_state.set_value(self._features_index, features)
        discrete_state.set_value(self._visibility_index, visibility)
