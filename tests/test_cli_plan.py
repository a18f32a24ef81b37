"""`drake-ibvs plan`: the JSON contract, the shipped example and clear errors (exit 2)."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from drake_ibvs.cli import main
from drake_ibvs.testing.synthetic_tasks import random_task

EXAMPLE = files("drake_ibvs") / "examples" / "paper_task.json"
OUTPUT_KEYS = {
    "views",
    "knot_points",
    "rotation_angle_deg",
    "rotation_angle_sd_deg",
    "view_sd_px",
    "eigenvalues",
    "fundamental_matrix",
    "projective_motion",
    "method",
    "reprojection_rms_px",
    "epipolar_rms_px",
    "kind",
    "distortion",
    "warnings",
}


def _write(tmp_path: Path, document: dict) -> Path:
    path = tmp_path / "input.json"
    path.write_text(json.dumps(document))
    return path


@pytest.fixture
def exact_input() -> dict:
    return random_task(np.random.default_rng(11)).to_plan_input(rounding=False, method="linear")


def test_shipped_example_plans_with_the_documented_output(tmp_path, capsys) -> None:
    out = tmp_path / "plan.json"
    assert main(["plan", str(EXAMPLE), "-o", str(out)]) == 0
    plan = json.loads(out.read_text())
    assert set(plan) == OUTPUT_KEYS
    assert len(plan["views"]) == 7 and set(plan["views"][0]) == {"left", "right"}
    assert np.array(plan["views"][0]["left"]).shape == (5, 2)
    assert np.array(plan["knot_points"]["left"]).shape == (7, 2)
    assert np.array(plan["eigenvalues"]).shape == (4, 2)
    assert np.array(plan["fundamental_matrix"]).shape == (3, 3)
    assert np.array(plan["projective_motion"]).shape == (4, 4)
    assert plan["method"] == "bundle"
    assert "planned 6 steps" in capsys.readouterr().err


def test_stdout_plan_reproduces_the_ground_truth(tmp_path, capsys) -> None:
    task = random_task(np.random.default_rng(11))
    document = task.to_plan_input(rounding=False, method="full", views=4)
    assert main(["plan", str(_write(tmp_path, document))]) == 0
    plan = json.loads(capsys.readouterr().out)
    views = np.array([[view["left"], view["right"]] for view in plan["views"]])
    np.testing.assert_allclose(views, task.true_views(4), atol=1e-6)
    assert plan["method"] == "full"
    assert abs(plan["rotation_angle_deg"] - np.rad2deg(task.true_rotation_angle)) < 1e-6


def test_image_size_undistorts_and_reports_the_lens(tmp_path, capsys) -> None:
    task = random_task(np.random.default_rng(11))
    document = task.to_plan_input(rounding=False, method="full", views=4)
    document["image_size"] = [task.rig.width, task.rig.height]
    assert main(["plan", str(_write(tmp_path, document))]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert abs(plan["distortion"]) < 1e-3  # a pinhole rig: no lens found
    views = np.array([[view["left"], view["right"]] for view in plan["views"]])
    np.testing.assert_allclose(views, task.true_views(4), atol=1e-3)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(colour="red"), "unknown input keys ['colour']"),
        (lambda d: d.pop("goal"), "missing input keys ['goal']"),
        (lambda d: d.update(views=0), "views must be a positive integer"),
        (lambda d: d.update(method="magic"), "unknown method 'magic'"),
        (lambda d: d.update(image_size=[300]), '"image_size" must be [width, height]'),
        (lambda d: d.update(image_size=[300, -1]), '"image_size" must be [width, height]'),
        (lambda d: d["initial"]["left"].pop(), '"initial": "left" and "right"'),
        (lambda d: [d[k][s].pop() for k in ("initial",) for s in ("left", "right")], "points"),
        (lambda d: d["goal"]["left"][0].__setitem__(0, float("nan")), "NaN"),
        (lambda d: d["initial"]["left"].__setitem__(1, d["initial"]["left"][0]), None),
        (
            lambda d: [
                d[k][s].__delitem__(slice(4, None))
                for k in ("initial", "goal")
                for s in ("left", "right")
            ],
            "at least 5",
        ),
    ],
)
def test_bad_input_exits_2_with_a_message(tmp_path, capsys, exact_input, change, message):
    change(exact_input)
    assert main(["plan", str(_write(tmp_path, exact_input))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drake-ibvs plan: error: ") and "Traceback" not in err
    if message is not None:
        assert message in err


def test_duplicate_gripper_points_are_refused(tmp_path, capsys, exact_input) -> None:
    for side in ("left", "right"):
        exact_input["initial"][side][1] = list(exact_input["initial"][side][0])
    assert main(["plan", str(_write(tmp_path, exact_input))]) == 2
    assert "same pixel" in capsys.readouterr().err


def test_unreadable_and_malformed_files_exit_2(tmp_path, capsys) -> None:
    assert main(["plan", str(tmp_path / "missing.json")]) == 2
    assert "cannot read" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["plan", str(bad)]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_version_is_the_installed_distribution_version(capsys) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"drake-ibvs {version('drake-ibvs')}"


def _shift_all(document: dict, shift: float) -> None:
    for key in ("calibration", "initial", "goal"):
        for side in ("left", "right"):
            document[key][side] = [[u + shift, v] for u, v in document[key][side]]


def test_pixels_far_from_the_origin_plan_and_beyond_any_image_exit_2(
    tmp_path, capsys, exact_input
) -> None:
    _shift_all(exact_input, 1e5)
    assert main(["plan", str(_write(tmp_path, exact_input))]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert np.min(np.array(plan["views"][3]["left"])[:, 0]) > 1e5
    _shift_all(exact_input, 1e12)
    assert main(["plan", str(_write(tmp_path, exact_input))]) == 2
    err = capsys.readouterr().err
    assert "beyond 1e+09 px" in err and "Traceback" not in err


def test_plan_json_says_how_far_to_trust_it(tmp_path):
    from drake_ibvs.plan_io import plan_from_file

    result, document = plan_from_file("drake_ibvs/examples/paper_task.json")
    assert document["rotation_angle_sd_deg"] == pytest.approx(np.rad2deg(result.rotation_angle_sd))
    assert 0 < document["rotation_angle_sd_deg"] < 90
    assert len(document["view_sd_px"]) == len(document["views"])
    assert all(0 <= sd < 50 for sd in document["view_sd_px"])
