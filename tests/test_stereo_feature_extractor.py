"""Tests for drake_ibvs.systems.stereo_feature_extractor, including one rendered scene."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    GeometryInstance,
    MakePhongIllustrationProperties,
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, ImageRgba8U, RgbdSensor

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.epipolar import symmetric_epipolar_distance
from drake_ibvs.systems.stereo_feature_extractor import (
    BLOB_EPIPOLAR,
    ExtractorMemory,
    StereoFeatureExtractor,
    camera_info_from_pinhole,
    make_rgbd_sensor,
    pinhole_from_camera_info,
)
from drake_ibvs.vision.blobs import BLOB_AMBIGUOUS
from drake_ibvs.vision.pinhole import PinholeCamera, rpy_to_rotation, stereo_measurement

LED_COLORS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]
)


def _image(rgb: np.ndarray) -> ImageRgba8U:
    h, w = rgb.shape[:2]
    img = ImageRgba8U(w, h)
    img.mutable_data[:, :, :3] = rgb
    img.mutable_data[:, :, 3] = 255
    return img


def test_fixed_images_layout() -> None:
    left = np.full((100, 120, 3), 90, np.uint8)
    right = np.full((100, 120, 3), 90, np.uint8)
    centres_l = np.array([[20, 30], [60, 30], [100, 30], [20, 70], [60, 70]])
    for c, col in zip(centres_l, LED_COLORS, strict=True):
        cv2.circle(left, tuple(int(x) for x in c), 5, tuple(float(x) for x in 220 * col), -1)
    for c, col in zip(centres_l[:4] + [3, 2], LED_COLORS[:4], strict=True):  # magenta hidden
        cv2.circle(right, tuple(int(x) for x in c), 5, tuple(float(x) for x in 220 * col), -1)
    sys = StereoFeatureExtractor(LED_COLORS, period=0.1)
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("left_image").FixValue(ctx, _image(left))
    sys.GetInputPort("right_image").FixValue(ctx, _image(right))
    assert np.all(np.isnan(sys.GetOutputPort("features").Eval(ctx)))
    sys.sample_now(ctx)
    f = sys.GetOutputPort("features").Eval(ctx)
    v = sys.GetOutputPort("visibility").Eval(ctx)
    assert f.shape == (20,) and v.shape == (10,)
    np.testing.assert_array_equal(v, [1, 1, 1, 1, 1, 1, 1, 1, 1, 0])
    np.testing.assert_allclose(f[:10].reshape(5, 2), centres_l, atol=1e-9)
    np.testing.assert_allclose(f[10:18].reshape(4, 2), centres_l[:4] + [3, 2], atol=1e-9)
    assert np.all(np.isnan(f[18:]))


def test_bad_parameters_raise() -> None:
    with pytest.raises(DrakeIbvsError):
        StereoFeatureExtractor([[0.5, 0.5, 0.5]])
    with pytest.raises(DrakeIbvsError):
        StereoFeatureExtractor(LED_COLORS, period=0.0)
    with pytest.raises(DrakeIbvsError):
        StereoFeatureExtractor(LED_COLORS, min_aera=3)


def test_camera_info_mapping() -> None:
    cam = PinholeCamera.from_pose(300, 240, 350.0, [0, 0, 0], [0, 0, 0])
    info = camera_info_from_pinhole(cam)
    assert (info.center_x(), info.center_y()) == (150.0, 120.0)
    back = pinhole_from_camera_info(info, RigidTransform())
    assert (back.cx, back.cy, back.fx, back.fy) == (cam.cx, cam.cy, cam.fx, cam.fy)


def _add_sphere(
    sg: SceneGraph, source, name: str, p_W: np.ndarray, radius: float, rgba: Rgba, label: int
) -> None:
    gi = GeometryInstance(RigidTransform(p_W), Sphere(radius), name)
    gi.set_illustration_properties(MakePhongIllustrationProperties(rgba.rgba))
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", rgba)
    perception.AddProperty("label", "id", RenderLabel(label))
    gi.set_perception_properties(perception)
    sg.RegisterAnchoredGeometry(source, gi)


def _add_box(sg: SceneGraph, source, name: str, X_WB: RigidTransform, size, rgba: Rgba) -> None:
    gi = GeometryInstance(X_WB, Box(*size), name)
    gi.set_illustration_properties(MakePhongIllustrationProperties(rgba.rgba))
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", rgba)
    perception.AddProperty("label", "id", RenderLabel(100))
    gi.set_perception_properties(perception)
    sg.RegisterAnchoredGeometry(source, gi)


@pytest.mark.parametrize("renderer", ["vtk", "gl"])
def test_rendered_features_agree_with_projection(renderer: str, request) -> None:
    """Drake's renderers vs PinholeCamera.project: the pixel-convention check."""
    if renderer == "gl":
        request.getfixturevalue("gl_display")
        engine = MakeRenderEngineGl(RenderEngineGlParams())
    else:
        engine = MakeRenderEngineVtk(RenderEngineVtkParams())
    builder = DiagramBuilder()
    sg = builder.AddSystem(SceneGraph())
    sg.AddRenderer("renderer", engine)
    source = sg.RegisterSource("scene")
    leds_W = np.array(
        [
            [0.06, 0.0, 0.52],
            [-0.07, 0.02, 0.5],
            [0.0, -0.05, 0.6],
            [0.03, 0.04, 0.41],
            [-0.04, 0.0, 0.44],
        ]
    )
    for i, (p, c) in enumerate(zip(leds_W, LED_COLORS, strict=True)):
        _add_sphere(sg, source, f"led{i}", p, 0.015, Rgba(*c, 1.0), i + 1)
    # Low-saturation clutter: a back wall and a brownish block.
    _add_box(sg, source, "wall", RigidTransform([0, 0.4, 0.5]), (3, 0.02, 3), Rgba(0.6, 0.6, 0.6))
    _add_box(
        sg,
        source,
        "block",
        RigidTransform([0.15, 0.1, 0.4]),
        (0.08, 0.08, 0.3),
        Rgba(0.6, 0.5, 0.45),
    )

    # Left: the brief's CameraInfo(300, 300, fov_y); right: from a PinholeCamera.
    fov_y = np.pi / 4
    info = CameraInfo(300, 300, fov_y)
    X_WL = RigidTransform(RollPitchYaw(-np.pi / 2, 0, -0.25), [-0.25, -1.0, 0.5])
    core = RenderCameraCore("renderer", info, ClippingRange(0.01, 10.0), RigidTransform())
    left_sensor = builder.AddSystem(
        RgbdSensor(
            sg.world_frame_id(),
            X_WL,
            ColorRenderCamera(core, False),
            DepthRenderCamera(core, DepthRange(0.02, 9.0)),
        )
    )
    left_cam = pinhole_from_camera_info(info, X_WL)
    assert left_cam.fy == pytest.approx(300 / (2 * np.tan(fov_y / 2)))
    right_cam = PinholeCamera.from_pose(
        300, 300, 300 / (2 * np.tan(fov_y / 2)), [0.25, -1.0, 0.5], [-np.pi / 2, 0, 0.25]
    )
    right_sensor = builder.AddSystem(make_rgbd_sensor(right_cam, sg.world_frame_id()))
    extractor = builder.AddSystem(StereoFeatureExtractor(LED_COLORS, period=0.1))
    for sensor, port in ((left_sensor, "left_image"), (right_sensor, "right_image")):
        builder.Connect(sg.get_query_output_port(), sensor.query_object_input_port())
        builder.Connect(sensor.color_image_output_port(), extractor.GetInputPort(port))
    diagram = builder.Build()

    sim = Simulator(diagram)
    sim.AdvanceTo(0.0)
    ctx = extractor.GetMyContextFromRoot(sim.get_context())
    features = extractor.GetOutputPort("features").Eval(ctx)
    visibility = extractor.GetOutputPort("visibility").Eval(ctx)
    expected, expected_vis = stereo_measurement(
        [left_cam, right_cam], leds_W, 0.0, None, round_to_pixels=False
    )
    np.testing.assert_array_equal(visibility, expected_vis)
    np.testing.assert_array_equal(visibility, 1.0)
    err = np.linalg.norm((features - expected).reshape(10, 2), axis=1)
    assert err.max() < 0.5, err
    # The uncorrected CameraInfo.intrinsic_matrix() projection is half a pixel off in u and v.
    K = info.intrinsic_matrix()
    p_C = np.c_[leds_W, np.ones(5)] @ X_WL.inverse().GetAsMatrix4()[:3].T
    uv_naive = (p_C @ K.T)[:, :2] / p_C[:, 2:]
    np.testing.assert_allclose(
        np.mean(features[:10].reshape(5, 2) - uv_naive, axis=0), [-0.5, -0.5], atol=0.2
    )


# --- Honest visibility: the extractor over a sequence of synthetic stereo frames ------------

# The paper rig (drake_ibvs.diagram.robot.DEFAULT_CAMERAS) and a rigid set of 5 LEDs.
_RIG = (
    PinholeCamera.from_pose(300, 300, 700.0, [-0.88, -0.18, 1.0], [-1.3164, 0.0, -1.5708]),
    PinholeCamera.from_pose(300, 300, 700.0, [-0.75, -0.67, 1.0], [-1.3161, 0.0, -1.0579]),
)
_LEDS_G = 2.0 * np.array(
    [[0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.0, 0.06, 0.0], [0.05, 0.05, 0.03], [-0.04, 0.03, 0.04]]
)
_LED_RADIUS_M = 0.009


def _pose_points(k: int) -> np.ndarray:
    """(5, 3) world LED centres at pose k of a slow, tumbling motion near the point both
    cameras look at, (0.12, -0.18, 1.26)."""
    R = rpy_to_rotation([0.3 * np.sin(0.4 * k), 0.25 * np.cos(0.3 * k), 0.2 * k])
    return _LEDS_G @ R.T + np.array([0.1 + 0.005 * k, -0.2 + 0.004 * k, 1.25 - 0.004 * k])


def _render(points_W: np.ndarray, camera: PinholeCamera, hide=(), extra=()) -> np.ndarray:
    """Discs of the LEDs' projected size; ``hide``: LEDs not drawn; ``extra``: (uv, colour
    index) discs of LED colours drawn too (reflections)."""
    img = np.full((camera.height, camera.width, 3), 100, np.uint8)
    uv, depth = camera.project(points_W)
    radius = camera.fx * _LED_RADIUS_M / depth
    for k, (c, r) in enumerate(zip(uv, radius, strict=True)):
        if k not in hide:
            cv2.circle(
                img,
                (int(c[0] * 16), int(c[1] * 16)),
                int(r * 16),
                tuple(float(x) for x in 230 * LED_COLORS[k]),
                -1,
                cv2.LINE_AA,
                4,
            )
    for c, k in extra:
        cv2.circle(
            img,
            (int(c[0] * 16), int(c[1] * 16)),
            int(radius[k] * 16),
            tuple(float(x) for x in 230 * LED_COLORS[k]),
            -1,
            cv2.LINE_AA,
            4,
        )
    return img


def _truth(points_W: np.ndarray) -> np.ndarray:
    return np.concatenate([cam.project(points_W)[0] for cam in _RIG])  # (10, 2)


def _run_frames(extractor, context, frames):
    """Feed (left, right) image pairs; return the last features (10, 2) and visibility."""
    for left, right in frames:
        extractor.GetInputPort("left_image").FixValue(context, _image(left))
        extractor.GetInputPort("right_image").FixValue(context, _image(right))
        extractor.sample_now(context)
    features = extractor.GetOutputPort("features").Eval(context).reshape(10, 2)
    return features, extractor.GetOutputPort("visibility").Eval(context)


def _learn(num_frames: int = 11):
    extractor = StereoFeatureExtractor(LED_COLORS, period=0.1)
    context = extractor.CreateDefaultContext()
    frames = [tuple(_render(_pose_points(k), cam) for cam in _RIG) for k in range(num_frames)]
    features, visibility = _run_frames(extractor, context, frames)
    np.testing.assert_array_equal(visibility, 1.0)
    np.testing.assert_allclose(features, _truth(_pose_points(num_frames - 1)), atol=0.5)
    return extractor, context


def test_the_extractor_learns_the_epipolar_geometry_from_the_leds():
    extractor, context = _learn()
    memory = extractor.memory(context)
    assert memory.fundamental is not None and len(memory.left_points) >= 30
    points = _pose_points(40)  # a pose it has not seen
    uv = _truth(points)
    assert np.max(symmetric_epipolar_distance(memory.fundamental, uv[:5], uv[5:])) < 1.0


def test_a_reflection_is_told_from_the_led_by_the_epipolar_check():
    k = 12
    points = _pose_points(k)
    uv = _truth(points)
    reflection = uv[3] + [45.0, 30.0]  # same colour and size as LED 3, off its epipolar line
    hidden_frame = (_render(points, _RIG[0], hide=(3,)), _render(points, _RIG[1]))
    frame = (_render(points, _RIG[0], extra=[(reflection, 3)]), _render(points, _RIG[1]))
    # Knowing F: LED 3 is found although it was not seen at the previous frame (no tracking).
    extractor, context = _learn()
    features, visibility = _run_frames(extractor, context, [hidden_frame, frame])
    np.testing.assert_array_equal(visibility, 1.0)
    np.testing.assert_allclose(features[3], uv[3], atol=0.5)
    # Not knowing F yet: the two blobs cannot be told apart, LED 3 is not seen on the left.
    fresh = StereoFeatureExtractor(LED_COLORS, period=0.1)
    fresh_context = fresh.CreateDefaultContext()
    features, visibility = _run_frames(fresh, fresh_context, [frame])
    assert visibility[3] == 0.0 and np.all(np.isnan(features[3]))
    assert visibility.sum() == 9
    assert fresh.memory(fresh_context).status[3] == BLOB_AMBIGUOUS


def test_a_reflection_where_the_led_is_hidden_fails_the_epipolar_check():
    k = 12
    points = _pose_points(k)
    uv = _truth(points)
    # LED 1 is hidden on the right, and a reflection of its colour appears elsewhere there.
    hidden_frame = (_render(points, _RIG[0]), _render(points, _RIG[1], hide=(1,)))
    frame = (
        _render(points, _RIG[0]),
        _render(points, _RIG[1], hide=(1,), extra=[(uv[6] + [-40.0, 35.0], 1)]),
    )
    extractor, context = _learn()
    features, visibility = _run_frames(extractor, context, [hidden_frame, frame])
    assert visibility[1] == 0.0 and visibility[6] == 0.0
    assert extractor.memory(context).status[6] == BLOB_EPIPOLAR
    others = [i for i in range(10) if i not in (1, 6)]
    np.testing.assert_allclose(features[others], uv[others], atol=0.5)


def test_plain_rule_without_blob_rules():
    points = _pose_points(3)
    uv = _truth(points)
    left = _render(points, _RIG[0], extra=[(uv[3] + [45.0, 30.0], 3)])
    right = _render(points, _RIG[1])
    plain = StereoFeatureExtractor(LED_COLORS, period=0.1, blob_rules=None)
    _, visibility = plain.extract(left, right)
    np.testing.assert_array_equal(visibility, 1.0)  # the reflection is taken silently
    with pytest.raises(DrakeIbvsError, match="fill_holes"):
        StereoFeatureExtractor(LED_COLORS, fill_holes=False)
    with pytest.raises(DrakeIbvsError, match="epipolar"):
        StereoFeatureExtractor(LED_COLORS, epipolar_tolerance_px=0.0)
    with pytest.raises(DrakeIbvsError, match="min_fundamental_points"):
        StereoFeatureExtractor(LED_COLORS, min_fundamental_points=5)


def test_memory_packs_into_one_vector_and_back():
    extractor, context = _learn(8)
    memory = extractor.memory(context)
    vector = memory.pack(150)
    assert vector.shape == (ExtractorMemory.packed_size(5, 150),)
    again = ExtractorMemory.unpack(vector, 5, 150)
    for name in ("last_centroid", "recent_area", "left_points", "right_points", "status"):
        np.testing.assert_array_equal(getattr(again, name), getattr(memory, name))
    np.testing.assert_array_equal(again.fundamental, memory.fundamental)
    assert again.frames_since_fit == memory.frames_since_fit
    empty = ExtractorMemory.unpack(ExtractorMemory.empty(5).pack(150), 5, 150)
    assert empty.fundamental is None and empty.last_view is None and len(empty.left_points) == 0
