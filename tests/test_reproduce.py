"""``drake-ibvs reproduce``: the report of the paper's results (drake_ibvs.report), written once
for the module (one random task in the Monte-Carlo section), and its parts alone."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_ibvs.analysis.metrics import eigenvalue_deviation
from drake_ibvs.cli import main
from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.report import ground_truth, reproduce
from drake_ibvs.report.paper_runs import PAPER_FINAL_Q
from drake_ibvs.station.arms import PUMA560
from drake_ibvs.station.robot import led_positions_from_q

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    report = reproduce(folder, tasks=1, jobs=1)
    return folder, report


def test_the_report_and_every_figure_it_names_are_written(report_dir):
    folder, report = report_dir
    text = (folder / "REPORT.md").read_text()
    assert json.loads((folder / "report.json").read_text()) == report
    names = [line.split("](", 1)[1].rstrip(")") for line in text.splitlines() if "![" in line]
    assert len(names) >= 9  # Figs. 7, 8, 9 and the Monte-Carlo figures
    for name in names:
        data = (folder / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
    runs = (folder / "monte-carlo" / "runs.jsonl").read_text().splitlines()
    assert len(runs) == 2  # one task, two controllers


def test_plain_ibvs_leaves_the_image_and_the_planned_runs_converge_in_view(report_dir):
    _, report = report_dir
    for case in report["cases"].values():
        assert case["runs"]["direct+true"]["status"] == "fov_exit"
        assert case["runs"]["planned+broyden"]["status"] == "converged"
        unbounded = case["runs"]["direct+true (image bounds ignored)"]
        assert unbounded["status"] != "converged" or "image bounds ignored" in unbounded["reason"]
        final = case["final_q"]
        assert len(final["paper"]) == 6 and final["ours_minus_goal_max_rad"] < 0.05


def test_table_i_orders_the_estimators_as_the_paper_does(report_dir):
    _, report = report_dir
    rows = {row["method"]: row for row in report["table_i"]["rows"]}
    assert set(rows) == {"linear", "reprojection", "full", "bundle"}
    # Five points: eq. 13 is at its minimum at the DLT's H (module docs of paper_estimators).
    assert rows["reprojection"]["deviation"] == pytest.approx(rows["linear"]["deviation"], 1e-6)
    assert rows["full"]["deviation"] < rows["linear"]["deviation"]
    assert rows["bundle"]["deviation"] < rows["full"]["deviation"]
    for row in rows.values():
        assert len(row["eigenvalues"]) == 4


def test_table_ii_views_are_within_the_papers_five_percent(report_dir):
    _, report = report_dir
    table = report["table_ii"]
    default = table["methods"]["bundle"]
    assert len(default["per_view"]) == table["views"] - 1
    assert 0 < default["max_percent_of_width"] < 5.0
    assert all(view["width_px"] > 30 for view in default["per_view"])


def test_the_numbers_of_the_text_are_those_of_the_json(report_dir):
    folder, report = report_dir
    text = (folder / "REPORT.md").read_text()
    for view in report["table_ii"]["methods"]["bundle"]["per_view"]:
        assert f"{view['mean_px']:.2f}" in text and f"{view['percent_of_width']:.1f}" in text
    for case in report["cases"].values():
        for run in case["runs"].values():
            assert run["reason"] in text
        assert " | ".join(f"{v:.4f}" for v in case["final_q"]["ours"]) in text
    tally = report["monte_carlo"]["summary"]
    assert [t["runs"] for t in tally] == [1, 1]


def test_the_straight_path_poses_join_the_two_poses_with_the_knot_on_a_line():
    case = load_scenario("paper-case1")
    fractions = np.linspace(0.0, 1.0, 5)
    poses = ground_truth.straight_path_poses(PUMA560, case.initial_q, case.goal_q, fractions, 0)
    np.testing.assert_allclose(poses[0], PUMA560.forward_kinematics(case.initial_q), atol=1e-12)
    np.testing.assert_allclose(poses[-1], PUMA560.forward_kinematics(case.goal_q), atol=1e-12)
    q = ground_truth.path_joint_angles(PUMA560, case.initial_q, case.goal_q, 4, 0)
    knots = np.array([led_positions_from_q(qk, PUMA560)[0] for qk in q])
    steps = np.diff(knots, axis=0)
    np.testing.assert_allclose(steps, np.broadcast_to(steps[0], steps.shape), atol=1e-6)
    turns = [
        Rotation.from_matrix(poses[k][:3, :3].T @ poses[k + 1][:3, :3]).magnitude()
        for k in range(4)
    ]
    np.testing.assert_allclose(turns, turns[0], atol=1e-9)


def test_ik_refuses_an_unreachable_pose():
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.0]
    with pytest.raises(DrakeIbvsError, match="no joint angles reach"):
        ground_truth.solve_ik(PUMA560, far, np.zeros(6))


def test_eigenvalue_deviation_is_zero_for_a_conjugated_displacement():
    rng = np.random.default_rng(3)
    motion = np.eye(4)
    motion[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.7]).as_matrix()
    motion[:3, 3] = [0.1, 0.2, 0.3]
    frame = rng.normal(size=(4, 4))
    H = 2.5 * frame @ motion @ np.linalg.inv(frame)
    assert eigenvalue_deviation(H, 0.7)[0] < 1e-6  # the screw's double 1 is defective
    assert eigenvalue_deviation(H, 0.9)[0] > 0.1


def test_the_paper_final_angles_lie_next_to_the_goals():
    for name, final in PAPER_FINAL_Q.items():
        goal = np.asarray(load_scenario(name).goal_q)
        assert np.max(np.abs(np.asarray(final) - goal)) < 0.05


@pytest.mark.parametrize(
    "arguments, words",
    [
        (["--tasks", "-1"], "--tasks must be an integer >= 0"),
        (["--jobs", "0"], "--jobs must be an integer >= 1"),
        (["--controllers", "planned+magic"], "REFERENCE+JACOBIAN"),
    ],
)
def test_bad_options_exit_2_before_any_run(tmp_path, capsys, arguments, words):
    assert main(["reproduce", "--output-dir", str(tmp_path / "out"), *arguments]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "out" / "REPORT.md").exists()


def test_an_output_dir_that_is_a_file_exits_2(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("")
    assert main(["reproduce", "--output-dir", str(target), "--tasks", "0"]) == 2
    assert "is not a folder" in capsys.readouterr().err
