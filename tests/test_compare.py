"""Controllers compared on many tasks: drake_ibvs.batch and ``drake-ibvs compare``."""

import json

import numpy as np
import pytest

from drake_ibvs import batch as cmp
from drake_ibvs import cli
from drake_ibvs.diagram.scenario import dump_scenario
from drake_ibvs.diagram.tasks import load_task, task_names
from drake_ibvs.errors import DrakeIbvsError


def test_parse_controller():
    assert cmp.parse_controller("planned+broyden") == ("planned", "broyden")
    assert cmp.parse_controller("direct+true-desired") == ("direct", "true-desired")
    for bad in ("planned", "planned+", "+broyden", "planned+exact", "direct-true", "a+b+c"):
        with pytest.raises(DrakeIbvsError, match="REFERENCE\\+JACOBIAN"):
            cmp.parse_controller(bad)


def test_task_names_writes_out_ranges():
    assert task_names(["paper-case1", "random-3:6", "random-9"]) == [
        "paper-case1",
        "random-3",
        "random-4",
        "random-5",
        "random-9",
    ]
    with pytest.raises(DrakeIbvsError, match="empty"):
        task_names(["random-5:5"])
    with pytest.raises(DrakeIbvsError, match="random-N"):
        load_task("random-3:6")  # a range is not a task
    with pytest.raises(DrakeIbvsError, match="leading"):
        load_task("random-01")


def test_task_names_are_files_only_when_a_file_exists(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "random-3").mkdir()  # a folder is not a scenario file
    assert load_task("random-3").name == "random-3"
    assert task_names(["random-3:5"]) == ["random-3", "random-4"]
    with pytest.raises(DrakeIbvsError, match="YAML file that exists"):
        load_task("random-3.yaml")
    (tmp_path / "random-7").write_text(dump_scenario(load_task("paper-case2")))
    assert load_task("random-7").name == "paper-case2"  # the file, not random task 7
    assert task_names(["random-7"]) == ["random-7"]


def _row(controller, converged=True, fov_exit=False, q_err=0.01, tool_mm=2.0, **extra):
    summary = {
        "converged": converged,
        "fov_exit": fov_exit,
        "final_image_error_px": 1.5,
        "final_joint_error_rad": q_err,
        "max_path_deviation_mm": 10.0 * q_err / 0.01,
        "sim_time_s": 12.0,
        "wall_time_s": 0.2,
    }
    return {
        "task": "t",
        "controller": controller,
        "summary": summary,
        "final_tool_position_error_mm": tool_mm,
        "final_tool_rotation_error_deg": 1.0,
        **extra,
    }


def test_summarize_counts_and_takes_errors_over_the_runs_in_view():
    rows = [
        _row("a", q_err=0.01, tool_mm=1.0, reexplorations=1),
        _row("a", q_err=0.03, tool_mm=3.0, reexplorations=0),
        _row("a", converged=False, fov_exit=True, q_err=1.0, tool_mm=90.0),
        _row("a", converged=True, fov_exit=True, q_err=0.001),  # in view? no: left it
        {"task": "t", "controller": "a", "error": "planning failed"},
        _row("b", converged=False, q_err=0.5),
        _row("c", tool_mm=None),
        _row("c", tool_mm=4.0),
    ]
    a, b = cmp.summarize(rows, ["a", "b"])
    assert (a["runs"], a["errors"], a["converged_in_view"], a["fov_exit"]) == (5, 1, 2, 2)
    assert a["within_joint_error_target"] == 1
    assert a["reexplored"] == 1 and b["reexplored"] == 0
    assert a["final_joint_error_rad"]["median"] == pytest.approx(0.02)
    assert a["final_joint_error_rad"]["p90"] == pytest.approx(np.percentile([0.01, 0.03], 90))
    assert a["final_tool_position_error_mm"]["median"] == pytest.approx(2.0)
    assert a["max_path_deviation_mm"]["median"] == pytest.approx(20.0)
    assert b["converged_in_view"] == 0 and b["final_joint_error_rad"]["median"] is None
    (c,) = cmp.summarize(rows, ["c"])  # a missing detail is left out of its statistic
    assert c["converged_in_view"] == 2 and c["final_tool_position_error_mm"]["median"] == 4.0
    assert cmp.summarize(rows)[0]["controller"] == "a"  # default order: first appearance
    assert cmp.summarize(rows, ["a"], joint_error_target=0.05)[0]["within_joint_error_target"] == 2
    table = cmp.format_table([a, b])
    assert "a " in table and "2/5" in table and "1/5" in table and "0.020/" in table
    assert table.splitlines()[-2].split()[:2] == ["b", "0/1"]


def test_write_report_writes_the_tally_and_one_figure_per_quantity(tmp_path):
    import cv2

    rows = [
        _row("planned+broyden", q_err=0.01),
        _row("planned+broyden", q_err=0.03),
        _row("direct+true", converged=False, fov_exit=True),
        {"task": "t", "controller": "direct+true", "error": "planning failed"},
        _row("direct+true", converged=False),  # in view, not settled
    ]
    written = cmp.write_report(tmp_path / "report", rows)
    assert [p.name for p in written] == [
        "compare.json",
        "outcomes.png",
        "joint_error.png",
        "tool_error.png",
        "path_deviation.png",
    ]
    document = json.loads(written[0].read_text())
    assert document["summary"] == cmp.summarize(rows)
    assert document["runs"] == rows
    for png in written[1:]:
        image = cv2.imread(str(png))
        assert image is not None and image.shape[0] > 100 and image.shape[1] > 300
    with pytest.raises(DrakeIbvsError, match="cannot write the report"):
        cmp.write_report(written[0] / "inside-a-file", rows)


def test_compare_runs_each_controller_on_each_task_and_seed():
    rows = cmp.compare(["paper-case1"], ["direct+true"], seeds=[0, 1])
    assert [(r["task"], r["seed"], r["controller"]) for r in rows] == [
        ("paper-case1", 0, "direct+true"),
        ("paper-case1", 1, "direct+true"),
    ]
    for row in rows:  # Fig. 7a: plain IBVS with the exact J leaves the image
        assert row["summary"]["fov_exit"] and not row["summary"]["converged"]
        assert row["stop_reason"] == "fov_exit"
        assert len(row["final_q"]) == 6
    (tally,) = cmp.summarize(rows)
    assert tally["fov_exit"] == 2 and tally["converged_in_view"] == 0


def test_compare_in_worker_processes_keeps_the_order():
    """Runs of very different lengths (a planned run converging at ~16 s against direct runs
    leaving the image at ~1.6 s) come back in task, seed, controller order."""
    tasks = ["paper-case1", "paper-case2"]
    controllers = ["planned+broyden", "direct+true"]
    rows = cmp.compare(tasks, controllers, seeds=[0, 1], jobs=2)
    expected = [(t, s, c) for t in tasks for s in (0, 1) for c in controllers]
    assert [(r["task"], r["seed"], r["controller"]) for r in rows] == expected
    for row in rows:
        planned = row["controller"] == "planned+broyden"
        assert row["summary"]["fov_exit"] != planned
        assert (row["summary"]["sim_time_s"] > 10.0) == planned


def test_a_failed_run_is_a_result(monkeypatch):
    import drake_ibvs.diagram.simulate as simulate_module

    def failing(*args, **kwargs):
        raise DrakeIbvsError("ImageTrajectoryPlanner: planning at t = 1.3 s failed")

    monkeypatch.setattr(simulate_module, "simulate", failing)
    (row,) = cmp.compare(["paper-case1"], ["planned+broyden"])
    assert "summary" not in row and "planning at t = 1.3 s failed" in row["error"]
    assert cmp.summarize([row])[0]["errors"] == 1

    def crashing(*args, **kwargs):
        raise RuntimeError("MultibodyPlant: the discrete solver failed")

    monkeypatch.setattr(simulate_module, "simulate", crashing)
    rows = cmp.compare(["paper-case1", "paper-case2"], ["planned+broyden"])
    assert [r["error"] for r in rows] == [
        "RuntimeError('MultibodyPlant: the discrete solver failed')"
    ] * 2


def test_command_reports_each_failure_reason_once(monkeypatch, capsys):
    import drake_ibvs.diagram.simulate as simulate_module

    def failing(*args, **kwargs):
        raise DrakeIbvsError("the gl renderer (RenderEngineGl) cannot start")

    monkeypatch.setattr(simulate_module, "simulate", failing)
    argv = ["compare", "paper-case1", "paper-case2", "--seeds", "0", "1", "2"]
    assert cli.main(argv) == 0  # failed runs are results
    out, err = capsys.readouterr()
    rows = out.splitlines()[2:4]  # the tally: 6 runs per controller, all failed
    assert [row.split()[:5] for row in rows] == [
        ["planned+broyden", "0/6", "0/6", "0/6", "6"],
        ["direct+true", "0/6", "0/6", "0/6", "6"],
    ]
    lines = [line for line in err.splitlines() if "error:" in line]
    assert lines == [
        "paper-case1 seed 0 planned+broyden and 11 more runs: error: the gl renderer "
        "(RenderEngineGl) cannot start"
    ]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"tasks": []}, "at least one task"),
        ({"controllers": []}, "at least one controller"),
        ({"controllers": ["planned+exact"]}, "REFERENCE\\+JACOBIAN"),
        ({"seeds": [-1]}, "non-negative integers"),
        ({"seeds": []}, "one or more"),
        ({"seeds": [0.5]}, "non-negative integers"),
        ({"jobs": 0}, "positive integer"),
        ({"features": "images"}, "features must be one of"),
        ({"renderer": "ogre"}, "renderer must be one of"),
        ({"tasks": ["paper-case1", "no-such-task"]}, "no-such-task"),
    ],
)
def test_compare_rejects_bad_input_before_running(kwargs, message, monkeypatch):
    import drake_ibvs.diagram.simulate as simulate_module

    def no_run(*args, **kwargs):
        raise AssertionError("a run started")

    monkeypatch.setattr(simulate_module, "simulate", no_run)
    args = {"tasks": ["paper-case1"], "controllers": ["direct+true"]} | kwargs
    with pytest.raises(DrakeIbvsError, match=message):
        cmp.compare(**args)


def test_command_prints_the_tally_and_writes_json(tmp_path, capsys):
    path = tmp_path / "out" / "compare.json"
    report = tmp_path / "report"
    argv = ["compare", "paper-case1", "--controllers", "direct+true", "--json", str(path)]
    assert cli.main([*argv, "--output-dir", str(report)]) == 0
    assert sorted(p.name for p in report.iterdir()) == [
        "compare.json",
        "joint_error.png",
        "outcomes.png",
        "path_deviation.png",
        "runs.jsonl",
        "tool_error.png",
    ]
    out = capsys.readouterr().out
    assert "direct+true" in out and "0/1" in out
    document = json.loads(path.read_text())
    assert document["tasks"] == ["paper-case1"]
    assert document["summary"][0]["fov_exit"] == 1
    assert document["runs"][0]["summary"]["fov_exit"] is True


@pytest.mark.parametrize(
    "argv, message",
    [
        (["paper-case1", "--controllers", "planned"], "REFERENCE+JACOBIAN"),
        (["random-4:2"], "is empty"),
        (["no-such-task"], "no-such-task"),
        (["paper-case1", "--jobs", "0"], "positive integer"),
        (["paper-case1", "--joint-error-target", "0"], "must be > 0"),
        (["paper-case1", "--seeds", "-1"], "non-negative integers"),
        (["no/such/task.yaml"], "YAML file that exists"),
        (["paper-case1", "--json", "/proc/no/such/compare.json"], "cannot write --json"),
        (["paper-case1", "--output-dir", "/proc/no/such"], "cannot write --output-dir"),
    ],
)
def test_command_bad_input_is_a_clear_error(argv, message, capsys):
    assert cli.main(["compare", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drake-ibvs compare: error:") and message in err
    assert "Traceback" not in err
