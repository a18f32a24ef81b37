"""Fast tests of the closed-loop diagram, ``simulate`` and the ``simulate`` sub-command.

The full acceptance runs (both paper cases, planned/direct, projected/rendered, to convergence)
are in ``benchmarks/simulation.py``; these check the wiring on short runs.
"""

import argparse
import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_ibvs.analysis import metrics
from drake_ibvs.cli import simulate as simulate_command
from drake_ibvs.diagram.builder import build_diagram
from drake_ibvs.diagram.scenario import load_scenario
from drake_ibvs.diagram.simulate import SUMMARY_KEYS, simulate
from drake_ibvs.diagram.tasks import load_task
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.robot import led_positions_from_q

PERIOD = 0.1


@pytest.fixture(scope="module")
def case1():
    return load_scenario("paper-case1")


@pytest.fixture(scope="module")
def planned_run(case1):
    """paper-case1, projected features, planned reference: 5 s (exploration, plan, servo)."""
    diagram, handles = build_diagram(case1.with_overrides({"features": {"source": "projected"}}))
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(5.0)
    return diagram, handles, simulator.get_context()


DIRECT = {"planner": {"reference": "direct"}}
DIRECT_TRUE = {**DIRECT, "jacobian": "true"}
UNBOUNDED = {"respect_image_bounds": False}


def test_ports_are_named_and_sized(planned_run):
    diagram, handles, _ = planned_run
    m = handles.num_points
    sizes = {
        "features": 4 * m,
        "visibility": 2 * m,
        "reference": 4 * m,
        "reference_rate": 4 * m,
        "jacobian": 4 * m * 6,
        "joint_velocity_command": 6,
        "joint_positions": 6,
        "desired_joint_positions": 6,
        "plant_state": 12,
    }
    for name, size in sizes.items():
        assert diagram.GetOutputPort(name).size() == size, name
    assert diagram.HasOutputPort("body_poses")
    assert diagram.num_input_ports() == 0
    # Everything is discrete: no ODE between the plant steps.
    assert diagram.CreateDefaultContext().num_continuous_states() == 0


def test_default_context_starts_at_rest_at_the_initial_pose(planned_run, case1):
    diagram, _, _ = planned_run
    context = diagram.CreateDefaultContext()
    np.testing.assert_allclose(
        diagram.GetOutputPort("joint_positions").Eval(context), case1.initial_q
    )
    np.testing.assert_allclose(
        diagram.GetOutputPort("desired_joint_positions").Eval(context), case1.initial_q
    )


def test_planner_plans_and_the_image_error_decreases(planned_run, case1):
    _, handles, context = planned_run
    planner_context = handles.planner.GetMyContextFromRoot(context)
    plan = handles.planner.get_plan(planner_context)
    assert plan is not None
    t0 = handles.planner.get_plan_start_time(planner_context)
    assert t0 == pytest.approx(1.3)  # 12 exploration moves of 0.1 s, then one period
    assert len(handles.planner.get_exploration_views(planner_context)) >= 6

    logs = {name: handles.loggers[name].FindLog(context) for name in ("features", "reference", "q")}
    times = logs["features"].sample_times()
    np.testing.assert_allclose(np.diff(times), PERIOD, atol=1e-9)
    assert times[-1] == pytest.approx(5.0)
    s = logs["features"].data().T
    s_star = logs["reference"].data().T
    q = logs["q"].data().T
    assert s.shape == (len(times), 20) and q.shape == (len(times), 6)
    # The reference is NaN before the plan, then starts on the initial image.
    assert np.all(np.isnan(s_star[times < t0 - 1e-9]))
    after = times > t0 + 1e-9
    assert np.all(np.isfinite(s_star[after]))
    np.testing.assert_allclose(s_star[after][0], s[1], atol=5.0)  # s[1]: the first image
    # The error to the goal decreases once the servo runs.
    error = metrics.image_error_rms(s, handles.goal_features)
    k0 = np.searchsorted(times, t0)
    assert error[-1] < error[k0] - 15.0, (error[k0], error[-1])
    # The arm moves towards the goal joint angles.
    assert np.abs(q[-1] - case1.goal_q).max() < np.abs(q[k0] - case1.goal_q).max() - 0.05


def test_exploration_moves_one_joint_at_a_time_and_returns(planned_run, case1):
    _, handles, context = planned_run
    log = handles.loggers["q"].FindLog(context)
    times, q = log.sample_times(), log.data().T
    k = int(np.argmin(np.abs(times - 0.1)))  # joint 1 at its "out" pose
    dq = q[k] - case1.initial_q
    assert dq[0] > 0.07 and np.all(np.abs(dq[1:]) < 0.02)
    back = int(np.argmin(np.abs(times - 1.3)))
    np.testing.assert_allclose(q[back], case1.initial_q, atol=0.01)


@pytest.mark.parametrize("initial_fit, scale", [(False, 0.51), (True, 1.0)])
def test_exploration_gives_the_first_jacobian(case1, initial_fit, scale):
    """After the exploration the Broyden estimate is the finite differences of the true J,
    times 0.51 with the scenario's 0.3 steps from J = 0, in full with the least-squares fit."""
    scenario = case1.replace(
        estimator=dataclasses.replace(case1.estimator, initial_fit=initial_fit)
    ).validate()
    diagram, handles = build_diagram(
        scenario.with_overrides({"features": {"source": "projected"}, "jacobian": "broyden"})
    )
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(1.4)  # 12 moves of 0.1 s, then the two periods of feature latency
    context = simulator.get_context()
    J = handles.jacobian.jacobian(handles.jacobian.GetMyContextFromRoot(context))
    _, truth = build_diagram(
        scenario.with_overrides({"features": {"source": "projected"}, "jacobian": "true"})
    )
    J_true = truth.jacobian.jacobian_at(np.asarray(case1.initial_q))
    # The best scalar fit of J to J_true, and what it leaves (pixel noise, finite differences).
    fitted = float(np.sum(J * J_true) / np.sum(J_true * J_true))
    assert abs(fitted - scale) < 0.06 * scale
    assert np.linalg.norm(J - fitted * J_true) < 0.4 * np.linalg.norm(fitted * J_true)


def test_direct_baseline_leaves_the_image_and_converges_if_the_bounds_are_ignored(case1):
    """Fig. 7a: plain IBVS with the exact J leaves the image; "the final goal seems to be
    achieved by ignoring the image limits in the simulation"."""
    bounded = simulate(case1, overrides=DIRECT_TRUE, duration=12.0)
    assert bounded.fov_exit and not bounded.converged
    assert bounded.details["stop_reason"] == "fov_exit"
    summary = simulate(case1, overrides={**DIRECT_TRUE, "features": UNBOUNDED}, duration=12.0)
    assert list(summary.to_dict()) == list(SUMMARY_KEYS)
    assert summary.converged and summary.fov_exit
    assert summary.final_image_error_px < case1.simulation.convergence_tolerance_px
    assert summary.sim_time_s < 12.0
    assert summary.details["stop_reason"] == "converged"
    assert summary.details["jacobian"] == "true"


@pytest.mark.parametrize("jacobian, at", [("true-desired", "desired"), ("true-mean", "mean")])
def test_true_jacobian_policies_are_switches_of_the_diagram(case1, jacobian, at):
    diagram, handles = build_diagram(
        case1.with_overrides({"features": {"source": "projected"}, "jacobian": jacobian})
    )
    assert handles.jacobian.at == at
    context = diagram.CreateDefaultContext()  # the arm at initial_q
    J = np.asarray(diagram.GetOutputPort("jacobian").Eval(context)).reshape(-1, 6)
    J_goal = handles.jacobian.jacobian_at(np.asarray(case1.goal_q))
    J_now = handles.jacobian.jacobian_at(np.asarray(case1.initial_q))
    expected = J_goal if at == "desired" else 0.5 * (J_now + J_goal)
    np.testing.assert_allclose(J, expected, rtol=1e-12, atol=1e-9)


def test_feature_leaving_the_image_stops_the_run(case1, tmp_path):
    # Tilt the left camera so the LEDs start 4 px from the top border: the exploration moves
    # push them out.
    cameras = [dataclasses.replace(c) for c in case1.cameras]
    cameras[0].rpy = [cameras[0].rpy[0] - 0.035, *cameras[0].rpy[1:]]
    scenario = case1.replace(cameras=cameras)
    summary = simulate(scenario, overrides=DIRECT, output_dir=tmp_path)
    assert summary.fov_exit and not summary.converged
    assert summary.sim_time_s < 1.3
    assert summary.details["stop_reason"] == "fov_exit"
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert list(saved) == list(SUMMARY_KEYS)
    assert saved["fov_exit"] is True and saved["max_path_deviation_mm"] is None
    for name in ("image_tracks_left.png", "image_tracks_right.png", "image_error.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "<html" in (tmp_path / "replay.html").read_text()[:2000].lower()

    # Ignoring the image bounds (the paper's convention): reported, but the run goes on.
    summary = simulate(scenario, overrides={**DIRECT, "features": UNBOUNDED}, duration=2.0)
    assert summary.fov_exit and summary.sim_time_s == pytest.approx(2.0)
    assert summary.details["stop_reason"] == "duration"


@pytest.mark.parametrize("renderer", ["vtk", "gl"])
def test_rendered_features_see_the_leds_where_the_model_projects_them(case1, renderer, request):
    if renderer == "gl":
        request.getfixturevalue("gl_display")
    diagram, handles = build_diagram(
        case1.with_overrides({"features": {"source": "rendered", "renderer": renderer}})
    )
    assert handles.scenario.features.renderer == renderer
    assert handles.sensors is not None
    assert diagram.HasOutputPort("left_image") and diagram.HasOutputPort("right_image")
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)  # the first sample, taken at t = 0 with the arm at rest
    context = simulator.get_context()
    s = diagram.GetOutputPort("features").Eval(context)
    np.testing.assert_array_equal(diagram.GetOutputPort("visibility").Eval(context), 1.0)
    p_W = led_positions_from_q(case1.initial_q)
    truth = np.concatenate([cam.project(p_W)[0].ravel() for cam in handles.cameras])
    assert np.abs(s - truth).max() < 1.5
    # The goal image comes from the renderer too (the task specification).
    goal_truth = np.concatenate(
        [cam.project(led_positions_from_q(case1.goal_q))[0].ravel() for cam in handles.cameras]
    )
    assert np.abs(handles.goal_features - goal_truth).max() < 1.5


def test_build_rejects_bad_options(case1):
    with pytest.raises(DrakeIbvsError, match="jacobian"):
        build_diagram(case1.with_overrides({"jacobian": "exact"}))
    with pytest.raises(DrakeIbvsError, match="renderer"):
        build_diagram(
            case1.with_overrides({"features": {"source": "rendered", "renderer": "ogre"}})
        )
    with pytest.raises(DrakeIbvsError, match="rendered"):
        build_diagram(
            case1.with_overrides(
                {"features": {"source": "rendered", "respect_image_bounds": False}}
            )
        )


def _parse(argv):
    parser = argparse.ArgumentParser(prog="drake-ibvs simulate")
    simulate_command.add_arguments(parser)
    return parser.parse_args(argv)


def test_command_takes_random_tasks_by_seed(capsys):
    assert load_task("random-3").name == "random-3"
    assert simulate_command.run(_parse(["random-x"])) == 2
    err = capsys.readouterr().err
    assert "random-N, N a seed >= 0" in err and "Traceback" not in err


def test_command_unknown_scenario_is_a_clear_error(capsys):
    assert simulate_command.run(_parse(["no-such-scenario"])) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "no-such-scenario" in err and "paper-case1" in err
    assert "Traceback" not in err


def test_command_gl_renderer_without_a_display_is_a_clear_error():
    """In a fresh process (a GL context made earlier in this one would outlive DISPLAY)."""
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    argv = ["simulate", "paper-case1", "--features", "rendered", "--renderer", "gl"]
    result = subprocess.run(
        [sys.executable, "-m", "drake_ibvs.cli", *argv], env=env, capture_output=True, text=True
    )
    assert result.returncode == 2 and result.stdout == ""
    assert "X display" in result.stderr and "xvfb-run" in result.stderr
    assert "Traceback" not in result.stderr


def test_command_bad_yaml_key_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ninitial_q: [0, 0, 0, 0, 0, 0]\nno_such_key: 1\n")
    assert simulate_command.run(_parse([str(path)])) == 2
    assert "no_such_key" in capsys.readouterr().err


@pytest.mark.parametrize(
    "setting, message",
    [
        ("convergence_tolerance_px: 0", "simulation.convergence_tolerance_px must be > 0"),
        ("convergence_joint_speed: -0.01", "simulation.convergence_joint_speed must be > 0"),
        ("convergence_hold_time: -1", "simulation.convergence_hold_time must be >= 0"),
    ],
)
def test_command_bad_convergence_settings_are_clear_errors(tmp_path, capsys, setting, message):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ninitial_q: [0, 0, 0, 0, 0, 0]\nsimulation:\n  " + setting + "\n")
    assert simulate_command.run(_parse([str(path)])) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_command_prints_the_summary_json(tmp_path, capsys):
    target = tmp_path / "out" / "summary.json"
    args = _parse(
        [
            "paper-case2",
            "--reference",
            "direct",
            "--duration",
            "0.5",
            "--noise",
            "1",
            "--seed",
            "3",
            "--json",
            str(target),
        ]
    )
    assert simulate_command.run(args) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)
    assert list(summary) == list(SUMMARY_KEYS)
    assert summary["sim_time_s"] == pytest.approx(0.5) and summary["converged"] is False
    assert json.loads(target.read_text()) == summary
    assert "paper-case2" in err and "timeout: the servo had not started" in err


def test_command_controller_options_decide_whether_direct_ibvs_leaves_the_image(capsys):
    """Figs. 7a/8a: plain IBVS with the exact J leaves the image with the scenario's servo
    (gain 3.75, no limits) and stays in view with PUMA-like limits (gain 2, 1 1 1 2 2 2)."""
    direct = ["paper-case1", "--reference", "direct", "--jacobian", "true", "--noise", "0"]
    assert simulate_command.run(_parse(direct)) == 0
    default = json.loads(capsys.readouterr().out)
    assert default["fov_exit"] and not default["converged"]
    limited = [*direct, "--gain", "2", "--max-joint-velocity", "1", "1", "1", "2", "2", "2"]
    assert simulate_command.run(_parse(limited)) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["converged"] and not summary["fov_exit"]


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (["--gain", "12"], "gain * camera_period must be < 1"),
        (["--gain", "-1"], "gain must be > 0"),
        (["--gain-at-goal", "-1"], "gain_at_goal must be > 0 (1/s), or null for a constant gain"),
        (["--gain-at-goal", "11"], "gain_at_goal * camera_period must be < 1"),
        (["--max-joint-velocity", "1", "2"], "6 positive limits"),
        (["--max-joint-velocity", "fast"], "six numbers"),
    ],
)
def test_command_bad_controller_options_are_clear_errors(option, message, capsys):
    assert simulate_command.run(_parse(["paper-case1", *option])) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("threshold, converges", [(None, False), (25.0, True)])
def test_reexploration_keeps_a_lost_track_in_view(threshold, converges):
    """random-124: the Broyden J loses the planned track and the features leave the image;
    with re-exploration the controller runs the moves again (the planner holds s*(t), the
    estimator refits J) and the run converges in view."""
    task = load_task("random-124")
    task = task.replace(
        exploration=dataclasses.replace(task.exploration, reexplore_tracking_error_px=threshold)
    )
    summary = simulate(task, overrides={"planner": {"reference": "planned"}, "jacobian": "broyden"})
    assert summary.fov_exit is not converges
    assert summary.converged is converges
    assert (summary.details["reexplorations"] > 0) is converges
    if converges:
        assert summary.final_image_error_px < 3.0


def test_command_says_when_the_run_reexplored(capsys):
    assert simulate_command.run(_parse(["random-124", "--jacobian", "broyden"])) == 0
    err = capsys.readouterr().err
    assert "converged in view" in err and "after 1 re-exploration(s)" in err
