"""The real-data benchmark's ground truth and measurement (benchmarks/real_data.py), on a few
pairs of OpenCV's stereo chessboard."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry import plan_trajectory
from drake_ibvs.testing import real_data

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "real_data.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("real_data_benchmark", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def board() -> tuple[np.ndarray, real_data.CalibratedRig]:
    corners, size = real_data.load_chessboard_corners()
    return corners, real_data.calibrate_chessboard_rig(corners, size)


def test_calibration_reprojects_the_measured_corners(board) -> None:
    corners, rig = board
    assert rig.rms_px < 1.0
    assert rig.distortion[0, 0] < -0.2  # the strong barrel distortion of the sample rig
    errors = np.array(
        [
            np.linalg.norm(rig.project(rig.board_points(p, np.arange(54))) - corners[p], axis=-1)
            for p in range(len(corners))
        ]
    )
    assert np.median(errors) < 0.5 and errors.max() < 6.0


def test_pairs_and_the_known_large_turn(board) -> None:
    corners, rig = board
    pairs = [(i, j) for i in range(13) for j in range(i + 1, 13) if rig.rotation_deg(i, j) >= 20]
    assert len(pairs) == 72
    # left11 -> left13 (poses 9 and 11): the turn the two-pose plan underestimates
    assert rig.rotation_deg(9, 11) == pytest.approx(48.6, abs=0.3)
    assert rig.rotation_deg(9, 11) == pytest.approx(rig.rotation_deg(11, 9))


def test_true_views_start_and_end_at_the_measured_corners(board) -> None:
    corners, rig = board
    indices = real_data.chessboard_gripper_indices()
    truth = rig.true_views(9, 11, indices, views=6)
    assert truth.shape == (7, 2, 6, 2)
    assert np.abs(truth[0] - corners[9][:, indices]).max() < 3.0
    assert np.abs(truth[-1] - corners[11][:, indices]).max() < 3.0
    # the knot point moves on a straight 3-D line: its midpoint view is the midpoint's image
    start, end = rig.board_points(9, indices[:1]), rig.board_points(11, indices[:1])
    np.testing.assert_allclose(truth[3][:, 0], rig.project((start + end) / 2)[:, 0], atol=1e-9)


def test_plan_arguments_hold_pixels_only_and_no_duplicate_gripper_corners(board) -> None:
    corners, _ = board
    extra = (0, 1, 2, 3, 4, 5)
    args = real_data.chessboard_plan_arguments(corners, 9, 11, extra)
    assert args["initial"].shape == args["goal"].shape == (2, 6, 2)
    assert args["extra_poses"].shape == (6, 2, 6, 2)
    assert args["calibration"].shape == (2, 13 * 54 - 6 * 8, 2)
    np.testing.assert_array_equal(args["initial"], corners[9][:, [0, 8, 53, 45, 21, 33]])
    with pytest.raises(DrakeIbvsError, match="different"):
        real_data.chessboard_plan_arguments(corners, 9, 9)


def test_extra_poses_follow_the_goal_cyclically(bench) -> None:
    assert bench.chessboard_extra_poses(6, 2, 11, 13) == (12, 0, 1, 3, 4, 5)
    assert bench.chessboard_extra_poses(0, 2, 11, 13) == ()


def test_one_pair_is_measured_for_each_setting(bench) -> None:
    job = {
        "dataset": "chessboard",
        "path": str(real_data.CHESSBOARD_CORNERS),
        "pair": (9, 11),
        "planner": "drake_ibvs.geometry:plan_trajectory",
        "methods": ["bundle"],
        "views": 6,
        "extra_poses": [0, 6],
    }
    records = bench.run_job(job)
    assert [(r["case"], r["extra_poses"]) for r in records] == [("11->13", 0), ("11->13", 6)]
    with_poses = records[1]
    assert with_poses["outcome"] in ("warned", "silent")
    # six extra poses fix the board's motion: the acceptance bound
    assert with_poses["angle_error_deg"] < 3.0
    assert with_poses["view_error_px"] < 10.0
    rows = bench.summarise(records)
    assert [row["extra_poses"] for row in rows] == [0, 6]
    assert all(row["cases"] == 1 for row in rows)
    assert "bundle" in bench.format_table(rows)
    # a bundle plan carries its angle's sd, and the row says whether its interval holds
    planned = [r for r in records if "angle_error_deg" in r]
    assert all(r["angle_sd_deg"] > 0 for r in planned)
    held = [r["angle_error_deg"] <= 1.645 * r["angle_sd_deg"] for r in planned]
    assert [row["angle_coverage_90"] for row in rows] == [float(h) for h in held]


def test_outcomes_of_a_stand_in_planner(bench, board) -> None:
    corners, rig = board
    args = real_data.chessboard_plan_arguments(corners, 9, 11, (0, 1, 2, 3, 4, 5))
    truth = rig.true_views(9, 11, real_data.chessboard_gripper_indices(), 6)

    def refuses(**_):
        raise DrakeIbvsError("refused")

    def crashes(**_):
        raise ValueError("bug")

    assert bench.measure_plan(refuses, args, "full", 48.6, truth)["outcome"] == "raised"
    assert bench.measure_plan(crashes, args, "full", 48.6, truth)["outcome"] == "crashed"
    record = bench.measure_plan(plan_trajectory, args, "full", 48.6, truth)
    assert record["outcome"] in ("warned", "silent", "raised")
    assert "angle_sd_deg" not in record  # `full` gives no sd
    assert bench.coverage_90([record]) is None
    assert bench.load_planner("drake_ibvs.geometry:plan_trajectory") is plan_trajectory


# --------------------------------------------------------------------------- turntable


def _write_turntable(folder: Path, frames: int = 12, step_deg: float = 10.0) -> np.ndarray:
    """A synthetic turntable sequence in the dinosaur's file format; returns `(F, 3, 4)` P."""
    rng = np.random.default_rng(3)
    K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    cameras = []
    for f in range(frames):
        turn = real_data.Rotation.from_euler("y", f * step_deg, degrees=True).as_matrix()
        R = real_data.Rotation.from_euler("x", 20, degrees=True).as_matrix() @ turn
        cameras.append(K @ np.hstack([R, np.array([[0.0], [0.0], [4.0]])]))
    cameras = np.array(cameras)
    points = rng.uniform(-1, 1, (60, 3))
    homogeneous = np.hstack([points, np.ones((60, 1))])
    pixels = np.einsum("fij,tj->tfi", cameras, homogeneous)
    pixels = pixels[..., :2] / pixels[..., 2:]
    # tracks 0-29 are seen in every frame, the others in frames 0-2 only
    pixels[30:, 3:] = -1.0
    np.savetxt(folder / real_data.TURNTABLE_TRACKS, pixels.reshape(60, -1), fmt="%.6f")
    cell = np.empty((1, frames), dtype=object)
    for f in range(frames):
        cell[0, f] = cameras[f]
    savemat(folder / real_data.TURNTABLE_CAMERAS, {"P": cell})
    return cameras


def test_turntable_loader_reads_tracks_and_cameras(tmp_path) -> None:
    cameras = _write_turntable(tmp_path)
    sequence = real_data.load_turntable(tmp_path)
    np.testing.assert_allclose(sequence.cameras, cameras)
    assert sequence.tracks.shape == (60, 12, 2)
    assert sequence.seen[:30].all() and not sequence.seen[30:, 3:].any()
    with pytest.raises(DrakeIbvsError, match="dino_Ps.mat"):
        real_data.load_turntable(tmp_path / "absent")


def test_turntable_windows_and_their_truth(tmp_path) -> None:
    _write_turntable(tmp_path)
    sequence = real_data.load_turntable(tmp_path)
    windows = real_data.turntable_windows(sequence)
    assert windows == [(a, 2) for a in (0, 2, 4, 6, 8)] + [(a, 4) for a in (0, 2, 4, 6)]
    window = real_data.turntable_window(sequence, 2, 4, views=6, max_points=20)
    assert window.initial.shape == window.goal.shape == (2, 20, 2)
    assert window.calibration.shape == (2, 10, 2)  # tracks 0-29 seen in frames 2, 3, less 20
    assert window.true_deg == pytest.approx(40.0, abs=1e-6)
    # exact data: the straight-path views start and end at the measured tracks
    np.testing.assert_allclose(window.true_views[0], window.initial, atol=1e-6)
    np.testing.assert_allclose(window.true_views[-1], window.goal, atol=1e-6)


def test_turntable_window_is_measured(bench, tmp_path) -> None:
    _write_turntable(tmp_path)
    job = {
        "dataset": "turntable",
        "path": str(tmp_path),
        "window": (0, 2),
        "planner": "drake_ibvs.geometry:plan_trajectory",
        "methods": ["full"],
        "views": 6,
        "extra_poses": [0],
    }
    (record,) = bench.run_job(job)
    assert record["case"] == "a=0 n=2" and record["points"] == 30
    assert record["true_deg"] == pytest.approx(20.0, abs=1e-6)
    assert record["outcome"] in ("raised", "warned", "silent")
    if record["outcome"] != "raised":
        # noise-free: the eigenvalue angle is a projective invariant, critical motion or not
        assert record["angle_error_deg"] < 1e-3


def test_missing_turntable_is_left_out_of_the_default_run(bench, tmp_path, capsys) -> None:
    out = tmp_path / "real.json"
    args = ["--quick", "--methods", "linear", "--extra-poses", "0", "--output", str(out)]
    code = bench.main([*args, "--turntable", str(tmp_path / "absent")])
    assert code == 0
    assert "turntable left out" in capsys.readouterr().err
    document = json.loads(out.read_text())
    assert set(document["skipped"]) == {"turntable"}
    assert {row["dataset"] for row in document["summary"]} == {"chessboard"}
    assert bench.main(["--datasets", "turntable", "--turntable", str(tmp_path / "absent")]) == 2


def test_turntable_gripper_selection(tmp_path) -> None:
    _write_turntable(tmp_path)
    sequence = real_data.load_turntable(tmp_path)
    picks = {
        selection: real_data.turntable_window(sequence, 0, 2, 6, 10, selection).track_ids
        for selection in real_data.TURNTABLE_SELECTIONS
    }
    np.testing.assert_array_equal(picks["first"], np.arange(10))
    np.testing.assert_array_equal(picks["last"], np.arange(20, 30))
    assert picks["spread"][0] == 0 and picks["spread"][-1] == 29 and len(picks["spread"]) == 10
    assert len(real_data.turntable_window(sequence, 0, 2, 6, 0).track_ids) == 30
    with pytest.raises(DrakeIbvsError, match="selection"):
        real_data.turntable_window(sequence, 0, 2, 6, 10, "random")


def _row(dataset, extra, method, median, p90, top, silent=0, silent_bad=0, failures=0):
    angles = {"median": median, "p90": p90, "max": top}
    return {"dataset": dataset, "extra_poses": extra, "method": method, "cases": 72,
            "silent": silent, "silent_bad": silent_bad, "failures": failures,
            "angle_error_deg": angles}  # fmt: skip


def test_targets_judge_the_default_method(bench) -> None:
    rows = [
        _row("chessboard", 0, "full", 10.8, 30, 48, silent=53, silent_bad=39),
        _row("chessboard", 0, "bundle", 10.2, 30, 42, silent=0),
        _row("chessboard", 6, "full", 10.8, 30, 56),
        _row("chessboard", 6, "bundle", 0.7, 2.2, 7.1),
        _row("turntable", 0, "full", 0.3, 0.9, 2.0),
        _row("turntable", 0, "bundle", 0.3, 0.9, 2.5),
    ]
    status = {t["target"]: t["status"] for t in bench.evaluate_targets(rows, "bundle")}
    assert status["chessboard, 0 extra poses: no plan without an error or a warning"] == "PASS"
    assert status["chessboard, 6 extra poses: median <= 1 deg, max <= 3 deg, no failures"] == (
        "FAIL"
    )
    assert status["turntable: median <= 0.35 deg, p90 <= 1 deg, max <= 3 deg"] == "PASS"
    lowest = [s for t, s in status.items() if "lowest median" in t]
    assert lowest == ["PASS", "PASS", "PASS"]  # ties count as no worse
    status = {t["target"]: t["status"] for t in bench.evaluate_targets(rows, "full")}
    assert status["chessboard, 0 extra poses: every plan > 3 deg off warns"] == "FAIL"
    assert bench.default_method("drake_ibvs.geometry:plan_trajectory") in bench.DEFAULT_METHODS


def test_turntable_intermediate_turns_as_extra_poses(bench, tmp_path) -> None:
    _write_turntable(tmp_path)
    sequence = real_data.load_turntable(tmp_path)
    window = real_data.turntable_window(sequence, 2, 4)
    assert window.between.shape == (3, 2, 30, 2)
    np.testing.assert_array_equal(window.between[0], sequence.tracks[:30, 3:5].transpose(1, 0, 2))
    job = {
        "dataset": "turntable",
        "path": str(tmp_path),
        "window": (0, 2),
        "planner": "drake_ibvs.geometry:plan_trajectory",
        "methods": ["full"],
        "views": 6,
        "between": True,
    }
    records = bench.run_job(job)
    assert [r["extra_poses"] for r in records] == [0, "between"]
    rows = bench.summarise(records)
    assert [row["extra_poses"] for row in rows] == [0, "between"]
