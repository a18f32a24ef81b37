"""Scenarios as data: loading, overrides through yaml_load_typed, and clear errors."""

import argparse

import pytest

from drake_ibvs.cli import simulate as simulate_command
from drake_ibvs.diagram.scenario import Scenario, builtin_scenarios, dump_scenario, load_scenario
from drake_ibvs.errors import DrakeIbvsError


def _parse(argv):
    parser = argparse.ArgumentParser(prog="drake-ibvs simulate")
    simulate_command.add_arguments(parser)
    return parser.parse_args(argv)


def test_builtin_scenarios_load_and_round_trip():
    assert {"paper-case1", "paper-case2"} <= set(builtin_scenarios())
    for name in builtin_scenarios():
        scenario = load_scenario(name)
        assert scenario.name == name
        again = Scenario.with_overrides(scenario, dump_scenario(scenario))
        assert dump_scenario(again) == dump_scenario(scenario)


def test_overrides_merge_into_nested_sections_and_leave_the_original_alone():
    case1 = load_scenario("paper-case1")
    changed = case1.with_overrides("{controller: {gain: 2}, features: {noise_px: 1}}")
    assert changed.controller.gain == 2.0 and changed.features.noise_px == 1.0
    assert changed.controller.gain_at_goal == case1.controller.gain_at_goal  # kept
    assert changed.planner == case1.planner
    assert case1.controller.gain == 3.75 and case1.features.noise_px == 3.0
    constant = case1.with_overrides({"controller": {"gain_at_goal": None}})
    assert constant.controller.gain_at_goal is None


@pytest.mark.parametrize(
    "overrides, message",
    [
        ("{controller: {gian: 2}}", "gian"),
        ("{planner: {method: ''}}", "planner.method"),
        ("{controller: {gain_at_goal: 0}}", "or null for a constant gain"),
        ("{exploration: {reexplore_tracking_error_px: 0}}", "null = never"),
        ("{exploration: {reexplore_stall_error_px: -1}}", "reexplore_stall_error_px"),
        ("{exploration: {reexplore_stall_time_s: 0}}", "reexplore_stall_time_s"),
        ("{robot: kuka}", "robot must be one of"),
        ("{cameras: []}", "exactly two cameras"),
        ("{features: {source: rendered, respect_image_bounds: false}}", "rendered features"),
        ("[1, 2", "overrides of scenario"),
    ],
)
def test_bad_overrides_name_what_is_wrong(overrides, message):
    with pytest.raises(DrakeIbvsError, match=message):
        load_scenario("paper-case1").with_overrides(overrides)


def test_an_empty_scenario_file_is_a_clear_error(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing here\n\n")
    with pytest.raises(DrakeIbvsError, match="the file is empty"):
        load_scenario(path)


def test_command_scenario_text_and_shorthands(capsys):
    args = _parse(["paper-case1", "--scenario-text", "{controller: {gain: 3}}", "--noise", "1"])
    overrides = simulate_command.shorthand_overrides(args)
    assert overrides["features"] == {"noise_px": 1.0}
    assert simulate_command.run(_parse(["paper-case1", "--scenario-text", "{nope: 1}"])) == 2
    assert "nope" in capsys.readouterr().err


def test_command_output_dir_that_is_a_file_is_a_clear_error(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("a file")
    argv = ["paper-case1", "--duration", "0.2", "--output-dir", str(target)]
    assert simulate_command.run(_parse(argv)) == 2
    err = capsys.readouterr().err
    assert "exists and is not a folder" in err and "Traceback" not in err


def test_a_start_with_leds_out_of_view_is_refused_before_the_run():
    from drake_ibvs.diagram.builder import build_diagram

    case1 = load_scenario("paper-case1")
    turned = case1.with_overrides({"initial_q": [case1.initial_q[0] + 1.5, *case1.initial_q[1:]]})
    with pytest.raises(DrakeIbvsError, match="at initial_q some LEDs are not seen.*outside"):
        build_diagram(turned)


def test_a_goal_led_hidden_by_the_arm_is_called_occluded():
    from drake_ibvs.diagram.tasks import load_task
    from drake_ibvs.station import make_station
    from drake_ibvs.station.feature_source import goal_features

    task = load_task("random-3").with_overrides({"features": {"source": "rendered"}})
    with pytest.raises(DrakeIbvsError, match="occluded"):
        goal_features(make_station(task), task.goal_q, task.features, task.camera_period)
