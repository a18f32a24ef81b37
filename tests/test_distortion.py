"""Tests of radial distortion removal (drake_ibvs.geometry.distortion)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from drake_ibvs.cli import main
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry import plan_trajectory
from drake_ibvs.geometry.distortion import (
    LENS_EVIDENCE,
    distort_division,
    estimate_division_distortion,
    lens_distortion_evidence,
    undistort_division,
    undistort_opencv,
)
from drake_ibvs.geometry.epipolar import estimate_fundamental, symmetric_epipolar_distance
from drake_ibvs.testing.synthetic_tasks import random_task

CORNERS = Path(__file__).resolve().parent / "data" / "stereo_chessboard_corners.json"


def _rms(left: np.ndarray, right: np.ndarray) -> float:
    F = estimate_fundamental(left, right)
    return float(np.sqrt(np.mean(symmetric_epipolar_distance(F, left, right) ** 2)))


def test_division_model_round_trip() -> None:
    points = np.random.default_rng(0).uniform(0, 300, (50, 2))
    distorted = distort_division(points, -0.12, (300, 300))
    assert np.abs(distorted - points).max() > 2.0  # a visible distortion
    np.testing.assert_allclose(undistort_division(distorted, -0.12, (300, 300)), points, atol=1e-9)


def test_division_distortion_is_recovered_from_correspondences_alone() -> None:
    task = random_task(np.random.default_rng(4), num_calibration=40)
    size = (task.rig.width, task.rig.height)
    left = np.vstack([task.calibration[0], task.initial[0], task.goal[0]])
    right = np.vstack([task.calibration[1], task.initial[1], task.goal[1]])
    k = -0.1
    distorted = [distort_division(x, k, size) for x in (left, right)]
    assert _rms(*distorted) > 0.1  # the pinhole F no longer fits
    estimate, F, rms = estimate_division_distortion(*distorted, size)
    assert estimate == pytest.approx(k, abs=2e-3)
    assert rms < 0.02
    assert F.shape == (3, 3)


def test_chessboard_division_model_explains_the_lens() -> None:
    """OpenCV's stereo chessboard (k1 = -0.27 from cv2.calibrateCamera): the division model,
    from the correspondences of two poses alone, brings F's epipolar RMS on all corners close
    to that with OpenCV's own distortion removed."""
    document = json.loads(CORNERS.read_text())
    points, size = np.array(document["corners"]), tuple(document["image_size"])
    left, right = points[:, 0].reshape(-1, 2), points[:, 1].reshape(-1, 2)
    raw = _rms(left, right)
    k, _, _ = estimate_division_distortion(
        points[:2, 0].reshape(-1, 2), points[:2, 1].reshape(-1, 2), size
    )
    assert -0.25 < k < -0.1  # barrel distortion, as OpenCV finds
    division = _rms(undistort_division(left, k, size), undistort_division(right, k, size))
    grid = np.zeros((54, 3), np.float32)
    grid[:, :2] = np.mgrid[:9, :6].T.reshape(-1, 2)
    known = []
    for side in (0, 1):
        images = [c[side].astype(np.float32) for c in points]
        _, K, d, _, _ = cv2.calibrateCamera([grid] * len(points), images, size, None, None)
        known.append(undistort_opencv(points[:, side].reshape(-1, 2), K, d))
    opencv = _rms(*known)
    assert division < 0.7 * raw
    assert opencv < division < 1.15 * opencv


def test_opencv_undistortion_inverts_projection_distortion() -> None:
    K = np.array([[500.0, 0, 320], [0, 510, 240], [0, 0, 1]])
    d = np.array([-0.27, 0.08, 0.001, -0.002, 0.0])
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.uniform(-0.5, 0.5, (30, 2)), np.full(30, 1.5)])
    ideal = (X @ K.T)[:, :2] / X[:, 2:]
    distorted, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, d)
    np.testing.assert_allclose(undistort_opencv(distorted.reshape(-1, 2), K, d), ideal, atol=1e-3)


def test_bad_distortion_input_raises_the_project_error() -> None:
    with pytest.raises(DrakeIbvsError, match="N >= 8"):
        estimate_division_distortion(np.zeros((5, 2)), np.zeros((5, 2)), (300, 300))
    with pytest.raises(DrakeIbvsError, match="image_size"):
        estimate_division_distortion(np.zeros((9, 2)), np.zeros((9, 2)), (0, 300))
    with pytest.raises(DrakeIbvsError, match="through infinity"):
        undistort_division(np.array([[0.0, 0.0]]), -2.0, (300, 300))
    with pytest.raises(DrakeIbvsError, match="3x3"):
        undistort_opencv(np.zeros((3, 2)), np.eye(2), np.zeros(5))


def _distorted_task(k: float):
    """A paper-like task whose every pixel went through a division-model lens k."""
    task = random_task(np.random.default_rng(4), num_calibration=40)
    size = (task.rig.width, task.rig.height)
    arguments = task.plan_arguments()
    lens = {
        key: distort_division(np.asarray(arguments[key]), k, size)
        for key in ("initial", "goal", "calibration")
    }
    truth = distort_division(task.true_views(), k, size)
    return dict(arguments, **lens), truth, size


def test_a_plan_with_the_image_size_undoes_the_lens_and_maps_the_views_back() -> None:
    arguments, truth, size = _distorted_task(-0.1)
    pinhole = plan_trajectory(**arguments)
    lens = plan_trajectory(**arguments, image_size=size)
    assert lens.distortion == pytest.approx(-0.1, abs=2e-3) and np.isnan(pinhole.distortion)
    error = np.linalg.norm(lens.views - truth, axis=-1).max()
    assert error < 0.05  # exact pixels: the views in the distorted image
    assert np.linalg.norm(pinhole.views - truth, axis=-1).max() > 10 * error
    np.testing.assert_allclose(lens.knot_points, lens.views[:, :, 0])


@pytest.mark.parametrize("size", [(0, 300), (300,), "300x300", (300.5, 300)])
def test_a_bad_image_size_is_refused(size) -> None:
    arguments, _, _ = _distorted_task(-0.1)
    with pytest.raises(DrakeIbvsError, match="image_size"):
        plan_trajectory(**arguments, image_size=size)


def _is_lens_warning(warning: str) -> bool:
    return warning.startswith("the correspondences fit a radially distorted lens")


def test_a_lens_the_pinhole_misses_is_found_from_the_raw_pixels() -> None:
    """Without the image size: the chessboard rig's lens scores far above the threshold,
    pinhole pixels far below it at +-1 and +-3 px, and exact ones show no gain at all."""
    document = json.loads(CORNERS.read_text())
    points = np.array(document["corners"])
    board = lens_distortion_evidence(points[:, 0].reshape(-1, 2), points[:, 1].reshape(-1, 2))
    assert board.significant and board.score > 3 * LENS_EVIDENCE
    assert board.distortion < 0 and board.lens_rms_px < 0.7 * board.pinhole_rms_px
    for noise in (0.0, 1.0, 3.0):
        task = random_task(np.random.default_rng(2), num_calibration=60)
        arguments = task.plan_arguments(noise, np.random.default_rng(3))
        left, right = (
            np.vstack([arguments[key][side] for key in ("initial", "goal", "calibration")])
            for side in (0, 1)
        )
        evidence = lens_distortion_evidence(left, right)
        assert not evidence.significant and evidence.score < LENS_EVIDENCE / 4
        # the test does not depend on where the pixels are
        shifted = lens_distortion_evidence(left + 1e4, right + 1e4)
        assert shifted.score == pytest.approx(evidence.score, rel=1e-3, abs=1e-3)
    assert lens_distortion_evidence(left[:7], right[:7]) is None


def test_a_plan_through_a_lens_it_does_not_model_says_so(tmp_path, capsys) -> None:
    arguments, _, size = _distorted_task(-0.1)
    plan = plan_trajectory(**arguments)
    assert any(_is_lens_warning(w) for w in plan.warnings)
    assert not any(
        _is_lens_warning(w) for w in plan_trajectory(**arguments, image_size=size).warnings
    )
    clean = random_task(np.random.default_rng(4), num_calibration=40)
    assert not any(_is_lens_warning(w) for w in plan_trajectory(**clean.plan_arguments()).warnings)

    def stereo(points):
        return {"left": np.asarray(points[0]).tolist(), "right": np.asarray(points[1]).tolist()}

    document = {key: stereo(arguments[key]) for key in ("initial", "goal", "calibration")}
    path, output = tmp_path / "input.json", tmp_path / "plan.json"
    path.write_text(json.dumps(document))
    assert main(["plan", str(path), "-o", str(output)]) == 0
    assert any(_is_lens_warning(w) for w in json.loads(output.read_text())["warnings"])
    assert "warning: the correspondences fit a radially distorted lens" in capsys.readouterr().err
