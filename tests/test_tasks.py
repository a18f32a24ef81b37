"""random_task: random servoing tasks of the paper's kind."""

from __future__ import annotations

import numpy as np
import pytest

from drake_ibvs.diagram.builder import build_diagram
from drake_ibvs.diagram.tasks import TaskSampling, random_task
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.arms import PUMA560
from drake_ibvs.station.cameras import rig_cameras
from drake_ibvs.station.robot import led_positions_from_q
from drake_ibvs.vision.pinhole import stereo_measurement


def test_a_task_is_reproducible_and_meets_its_constraints() -> None:
    sampling = TaskSampling()
    task = random_task(3, sampling=sampling)
    again = random_task(3, sampling=sampling)
    assert task.name == "random-3" and task.features.seed == 3
    np.testing.assert_array_equal(task.initial_q, again.initial_q)
    np.testing.assert_array_equal(task.goal_q, again.goal_q)
    assert not np.allclose(random_task(4).goal_q, task.goal_q)

    leds0, leds1 = led_positions_from_q(task.initial_q), led_positions_from_q(task.goal_q)
    assert np.linalg.norm(leds0.mean(axis=0) - leds1.mean(axis=0)) >= sampling.min_distance_m
    R0 = PUMA560.forward_kinematics(task.initial_q)[:3, :3]
    R1 = PUMA560.forward_kinematics(task.goal_q)[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(R0.T @ R1) - 1.0) / 2.0, -1.0, 1.0)))
    assert angle >= sampling.min_rotation_deg
    assert min(abs(task.initial_q[4]), abs(task.goal_q[4])) >= np.radians(
        sampling.min_wrist_bend_deg
    )
    cameras = rig_cameras(task.robot, task.cameras)
    for leds in (leds0, leds1):
        s, visible = stereo_measurement(cameras, leds, 0.0, None, round_to_pixels=False)
        assert np.all(visible == 1.0)
        u, v = s[0::2], s[1::2]
        assert np.all(u >= sampling.margin_px - 0.5) and np.all(u <= 299.5 - sampling.margin_px)
        assert np.all(v >= sampling.margin_px - 0.5) and np.all(v <= 299.5 - sampling.margin_px)


def test_the_diagram_builds_the_task_and_sees_its_goal() -> None:
    task = random_task(5)
    _, handles = build_diagram(task)
    assert np.all(np.isfinite(handles.goal_features))
    np.testing.assert_array_equal(handles.initial_q, task.initial_q)


def test_bad_seed_or_impossible_constraints_are_clear_errors() -> None:
    for seed in (-1, 1.5, "3", None):
        with pytest.raises(DrakeIbvsError, match="non-negative integer"):
            random_task(seed)
    with pytest.raises(DrakeIbvsError, match="joint_spread_rad"):
        TaskSampling(joint_spread_rad=0.0)
    with pytest.raises(DrakeIbvsError, match="path_samples"):
        TaskSampling(path_samples=1)
    with pytest.raises(DrakeIbvsError, match="no task in 50 draws"):
        random_task(0, sampling=TaskSampling(min_distance_m=5.0, max_tries=50))


def test_random_tasks_on_the_second_arm():
    from drake_ibvs.diagram.tasks import load_task

    task = load_task("random-2", robot="ur5e")
    assert task.name == "ur5e-random-2" and task.robot == "ur5e"
    assert task.cameras == load_task("ur5e-case1").cameras
    assert task.initial_q != load_task("ur5e-case1").initial_q
