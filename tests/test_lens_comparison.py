"""Plans with the lens model (``image_size``) on OpenCV's stereo chessboard: seeded by the
pinhole plan, compared with it, and warned where the lens model does not settle the plan."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from drake_ibvs.cli import main
from drake_ibvs.geometry import plan_trajectory
from drake_ibvs.geometry.lens_comparison import DISAGREEMENT_Z, transfer_plane
from drake_ibvs.testing import real_data


@cache
def _board():
    corners, size = real_data.load_chessboard_corners()
    return corners, size, real_data.calibrate_chessboard_rig(corners, size)


def _pair(initial: int, goal: int, num_extra: int) -> tuple[dict, tuple[int, int], float]:
    """The planner's arguments for the board moving from pose `initial` to `goal`, with the
    `num_extra` poses after `goal` (cyclic) as extra poses; the image size; the true turn."""
    corners, size, rig = _board()
    order = [(goal + s) % len(corners) for s in range(1, len(corners))]
    extra = tuple(p for p in order if p != initial)[:num_extra]
    arguments = real_data.chessboard_plan_arguments(corners, initial, goal, extra)
    return arguments, size, rig.rotation_deg(initial, goal)


def _standard_deviations_apart(plan, other) -> float:
    """How far apart two plans' turns are, in standard deviations of their difference."""
    gap = abs(plan.rotation_angle - other.rotation_angle)
    return gap / np.hypot(plan.rotation_angle_sd, other.rotation_angle_sd)


def _document(arguments: dict, size: tuple[int, int]) -> dict:
    def stereo(points):
        return {"left": points[0].tolist(), "right": points[1].tolist()}

    return {
        "initial": stereo(arguments["initial"]),
        "goal": stereo(arguments["goal"]),
        "calibration": stereo(arguments["calibration"]),
        "extra_poses": [stereo(pose) for pose in arguments["extra_poses"]],
        "image_size": list(size),
    }


def _cli(tmp_path, capsys, document: dict) -> tuple[int, dict, str]:
    path, output = tmp_path / "input.json", tmp_path / "plan.json"
    path.write_text(json.dumps(document))
    status = main(["plan", str(path), "-o", str(output)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, json.loads(output.read_text()) if status == 0 else {}, err


def test_transfer_plane_follows_a_projective_change_of_frame() -> None:
    rng = np.random.default_rng(3)
    poses = np.concatenate([rng.normal(size=(3, 6, 3)), np.ones((3, 6, 1))], axis=-1)
    poses[..., 2] = 0.3 * np.arange(3)[:, None]  # each pose planar, the poses on 3 planes
    T = np.eye(4) + 0.2 * rng.normal(size=(4, 4))
    plane = rng.normal(size=4)
    mapped = transfer_plane(poses, poses @ T.T, plane)
    expected = np.linalg.solve(T.T, plane)
    assert abs(abs(mapped @ expected) / np.linalg.norm(expected) - 1) < 1e-9
    flat = poses.copy()
    flat[..., 2] = 0.0  # every point on one plane: the change of frame is not fixed
    assert transfer_plane(flat, flat @ T.T, plane) is None


def test_a_planar_gripper_with_extra_poses_plans_right_through_the_lens() -> None:
    """Undistorted, the board is planar and the bundle's plane search has no scores; the
    pinhole plan's plane at infinity starts it (this pair was 139 deg off without)."""
    arguments, size, truth = _pair(0, 2, 6)
    plan = plan_trajectory(**arguments, image_size=size)
    assert abs(np.rad2deg(plan.rotation_angle) - truth) < 1.0
    assert plan.distortion == pytest.approx(-0.16, abs=0.01)
    assert not plan.warnings


def test_a_lens_fit_worse_than_the_pinhole_one_falls_back_with_a_warning(
    tmp_path, capsys
) -> None:
    """Poses 7 -> 8 (106.5 deg) with six extra poses: the lens model's search ends in a poor
    fit that turns 177.9 deg, which would be refused as a half turn; the pinhole plan is
    kept, with a warning, and its turn is right."""
    arguments, size, truth = _pair(7, 8, 6)
    plan = plan_trajectory(**arguments, image_size=size)
    pinhole = plan_trajectory(**arguments)
    assert any("with the lens model (division k = -0.159)" in w for w in plan.warnings)
    assert np.isnan(plan.distortion)  # planned on the pixels as given
    np.testing.assert_allclose(plan.views, pinhole.views)
    assert abs(np.rad2deg(plan.rotation_angle) - truth) < 1.0
    status, document, err = _cli(tmp_path, capsys, _document(arguments, size))
    assert status == 0 and document["distortion"] is None
    assert "warning: with the lens model (division k = -0.159) the best fit found" in err


def test_plans_that_disagree_with_and_without_the_lens_get_a_warning(tmp_path, capsys) -> None:
    """Two poses of the nearly planar board: the lens changes the turn by 4.7 deg, nine
    standard deviations; the plan is 3.6 deg off."""
    arguments, size, truth = _pair(0, 1, 0)
    plan = plan_trajectory(**arguments, image_size=size)
    pinhole = plan_trajectory(**arguments)
    assert _standard_deviations_apart(plan, pinhole) > DISAGREEMENT_Z
    assert any(w.startswith("the plan depends on the lens model") for w in plan.warnings)
    assert abs(np.rad2deg(plan.rotation_angle) - truth) > 3.0  # what the warning is for
    status, document, err = _cli(tmp_path, capsys, _document(arguments, size))
    assert status == 0
    assert any(w.startswith("the plan depends on the lens model") for w in document["warnings"])
    assert "warning: the plan depends on the lens model: with it (division k = -0.159)" in err


def test_a_gripper_flat_in_one_pose_and_solid_in_the_other_gets_a_warning(
    tmp_path, capsys
) -> None:
    """Pose 0 of the board stays solid-looking once undistorted (3.8 times the noise) and
    pose 11 is flat: the plans agree with and without the lens, and are 9.6 deg off."""
    arguments, size, truth = _pair(0, 11, 0)
    plan = plan_trajectory(**arguments, image_size=size)
    assert abs(np.rad2deg(plan.rotation_angle) - truth) > 3.0
    message = "the gripper points are coplanar at the goal pose"
    assert any(w.startswith(message) for w in plan.warnings)
    assert not any("coplanar" in w for w in plan_trajectory(**arguments).warnings)
    status, _, err = _cli(tmp_path, capsys, _document(arguments, size))
    assert status == 0 and f"warning: {message}" in err


def test_a_pinhole_plan_that_misfits_the_pixels_does_not_warn_a_good_lens_plan() -> None:
    """Six poses of pair 5-12: the pinhole plan is 7 deg off, many standard deviations from
    the lens plan, but its fit is poor (the lens bends the board) and the lens fit is not,
    so the disagreement is the pinhole's bias, not the lens plan's doubt."""
    arguments, size, truth = _pair(5, 12, 6)
    plan = plan_trajectory(**arguments, image_size=size)
    pinhole = plan_trajectory(**arguments)
    assert _standard_deviations_apart(plan, pinhole) > DISAGREEMENT_Z
    assert any(w.startswith("the bundle adjustment's RMS") for w in pinhole.warnings)
    assert not plan.warnings
    assert abs(np.rad2deg(plan.rotation_angle) - truth) < 1.5
