"""Tests for drake_ibvs.vision.pinhole."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.sensors import CameraInfo

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.vision.pinhole import PinholeCamera, rpy_to_rotation, stereo_measurement


def _stereo_rig() -> tuple[PinholeCamera, PinholeCamera]:
    left = PinholeCamera.from_pose(300, 300, 400.0, [-0.3, -1.5, 0.5], [-np.pi / 2, 0, -0.2])
    right = PinholeCamera.from_pose(300, 300, 400.0, [0.3, -1.5, 0.5], [-np.pi / 2, 0, 0.2])
    return left, right


def test_rpy_matches_drake() -> None:
    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        expected = RollPitchYaw(rpy).ToRotationMatrix().matrix()
        np.testing.assert_allclose(rpy_to_rotation(rpy), expected, atol=1e-12)


def test_from_pose_matches_drake_rigid_transform() -> None:
    xyz, rpy = [0.1, -0.2, 0.3], [0.3, -0.4, 1.1]
    cam = PinholeCamera.from_pose(640, 480, 500.0, xyz, rpy)
    X = RigidTransform(RollPitchYaw(rpy), xyz).GetAsMatrix4()
    np.testing.assert_allclose(cam.X_WC, X, atol=1e-12)
    np.testing.assert_allclose(cam.X_CW @ cam.X_WC, np.eye(4), atol=1e-12)
    assert (cam.cx, cam.cy) == (319.5, 239.5)
    np.testing.assert_array_equal(cam.K, [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]])


def test_project_hand_example() -> None:
    # Camera at the origin looking along world +z (identity pose): u = fx x / z + cx.
    cam = PinholeCamera(320, 240, 200.0, 250.0, 159.5, 119.5, np.eye(4))
    uv, depth = cam.project([[0.0, 0.0, 2.0], [0.5, -0.2, 2.0], [1.0, 1.0, 4.0]])
    np.testing.assert_allclose(uv, [[159.5, 119.5], [209.5, 94.5], [209.5, 182.0]])
    np.testing.assert_allclose(depth, [2.0, 2.0, 4.0])
    # Camera 1 m behind along world -y, optical axis along world +y: yaw/roll convention.
    # C's z = W's +y, C's x = W's +x, C's y = W's -z  <=> roll = -pi/2.
    cam2 = PinholeCamera.from_pose(100, 100, 100.0, [0, -1, 0], [-np.pi / 2, 0, 0])
    uv2, d2 = cam2.project([[0.1, 0.0, 0.2]])
    np.testing.assert_allclose(d2, [1.0], atol=1e-12)
    np.testing.assert_allclose(uv2, [[49.5 + 10.0, 49.5 - 20.0]], atol=1e-9)


def test_projection_matrix_consistent() -> None:
    left, _ = _stereo_rig()
    pts = np.random.default_rng(0).uniform(-0.3, 0.3, size=(7, 3)) + [0, 0, 0.5]
    uv, _ = left.project(pts)
    x = np.c_[pts, np.ones(7)] @ left.projection_matrix.T
    np.testing.assert_allclose(x[:, :2] / x[:, 2:], uv, atol=1e-9)


def test_behind_and_outside_not_in_image() -> None:
    cam = PinholeCamera(100, 80, 100.0, 100.0, 49.5, 39.5, np.eye(4))
    pts = np.array(
        [
            [0.0, 0.0, 1.0],  # centre
            [0.0, 0.0, -1.0],  # behind
            [0.0, 0.0, 0.0],  # at the centre of projection
            [0.6, 0.0, 1.0],  # u = 109.5 > 99.5
            [-0.4999, -0.3999, 1.0],  # u = -0.49, v = -0.49: on pixel (0, 0)
            [-0.5001, 0.0, 1.0],  # u = -0.51: off the sensor
            [0.5, 0.0, 1.0],  # u = 99.5: the open edge
        ]
    )
    uv, depth = cam.project(pts)
    assert np.all(np.isnan(uv[1])) and np.all(np.isnan(uv[2]))
    np.testing.assert_array_equal(cam.in_image(uv), [True, False, False, False, True, False, False])


def test_drake_intrinsics_round_trip() -> None:
    info = CameraInfo(300, 300, np.pi / 4)
    # Drake's documented convention: centre (w/2 - 0.5, h/2 - 0.5), f = h / (2 tan(fov/2)).
    assert (info.center_x(), info.center_y()) == (149.5, 149.5)
    assert info.focal_y() == pytest.approx(150.0 / np.tan(np.pi / 8))
    cam = PinholeCamera.from_drake_intrinsics(
        300, 300, info.focal_x(), info.focal_y(), info.center_x(), info.center_y(), np.eye(4)
    )
    assert (cam.cx, cam.cy) == (149.0, 149.0)  # the renderer's optical axis, pixel centres
    assert cam.drake_intrinsics()[4:] == (149.5, 149.5)
    centred = PinholeCamera.from_pose(300, 300, 400.0, [0, 0, 0], [0, 0, 0])
    assert centred.drake_intrinsics()[4:] == (150.0, 150.0)


def test_bad_parameters_raise() -> None:
    with pytest.raises(DrakeIbvsError):
        PinholeCamera(0, 10, 1.0, 1.0, 0.0, 0.0, np.eye(4))
    with pytest.raises(DrakeIbvsError):
        PinholeCamera(10, 10, -1.0, 1.0, 0.0, 0.0, np.eye(4))
    with pytest.raises(DrakeIbvsError):
        PinholeCamera(10, 10, 1.0, 1.0, 0.0, 0.0, 2 * np.eye(4))
    left, right = _stereo_rig()
    with pytest.raises(DrakeIbvsError):
        stereo_measurement([left, right], np.zeros((5, 3)), -1.0, None)
    with pytest.raises(DrakeIbvsError):
        stereo_measurement([left, right], np.zeros((5, 3)), 3.0, None)


def test_stereo_measurement_layout_and_exactness() -> None:
    left, right = _stereo_rig()
    pts = np.random.default_rng(1).uniform(-0.15, 0.15, size=(5, 3)) + [0, 0, 0.5]
    f, vis = stereo_measurement([left, right], pts, 0.0, None, round_to_pixels=False)
    assert f.shape == (20,) and vis.shape == (10,)
    np.testing.assert_array_equal(vis, 1.0)
    np.testing.assert_allclose(f[:10].reshape(5, 2), left.project(pts)[0])
    np.testing.assert_allclose(f[10:].reshape(5, 2), right.project(pts)[0])


def test_noise_bounded_integer_and_reproducible() -> None:
    left, right = _stereo_rig()
    pts = np.random.default_rng(2).uniform(-0.15, 0.15, size=(5, 3)) + [0, 0, 0.5]
    exact, _ = stereo_measurement([left, right], pts, 0.0, None, round_to_pixels=False)
    a = 3.0
    errors = []
    for k in range(200):
        f, vis = stereo_measurement([left, right], pts, a, np.random.default_rng([7, k]))
        assert np.all(vis == 1.0)
        np.testing.assert_array_equal(f, np.round(f))  # integer pixels
        errors.append(f - exact)
    errors = np.abs(np.array(errors))
    assert errors.max() <= a + 0.5 + 1e-12
    assert errors.max() > a  # the bound is actually approached
    f1, _ = stereo_measurement([left, right], pts, a, np.random.default_rng(42))
    f2, _ = stereo_measurement([left, right], pts, a, np.random.default_rng(42))
    f3, _ = stereo_measurement([left, right], pts, a, np.random.default_rng(43))
    np.testing.assert_array_equal(f1, f2)
    assert np.any(f1 != f3)


def test_points_outside_or_behind_not_seen() -> None:
    cam = PinholeCamera(100, 100, 100.0, 100.0, 49.5, 49.5, np.eye(4))
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [2.0, 0.0, 1.0], [0.0, -0.497, 1.0]])
    rng = np.random.default_rng(0)
    f, vis = stereo_measurement([cam, cam], pts, 3.0, rng)
    np.testing.assert_array_equal(vis, [1, 0, 0, 1, 1, 0, 0, 1])
    f = f.reshape(2, 4, 2)
    assert np.all(np.isnan(f[:, 1:3])) and np.all(np.isfinite(f[:, [0, 3]]))
    # A seen point near the border is clipped onto the image, never off it.
    assert np.all((f[:, 3] >= 0) & (f[:, 3] <= 99))
    # Without bounds the point outside the image is seen; behind the camera still is not.
    f, vis = stereo_measurement([cam, cam], pts, 0.0, None, respect_bounds=False)
    np.testing.assert_array_equal(vis, [1, 0, 1, 1, 1, 0, 1, 1])
    assert f[4] == 250.0  # u = 249.5, rounded half to even
