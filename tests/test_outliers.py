"""Gripper tracks that slip off the rigid motion are found from the pixels and left out."""

from __future__ import annotations

import numpy as np
import pytest

from drake_ibvs.geometry import outliers, plan_trajectory
from drake_ibvs.geometry.motion import estimate_motion_linear
from drake_ibvs.geometry.reconstruction import reconstruct
from drake_ibvs.testing.synthetic_tasks import random_task

SLIPPED = [3, 11]


def _task(seed: int):
    return random_task(np.random.default_rng([5, seed]), num_points=20)


def _arguments(
    task, seed: int, slipped: list[int], slip_m: float = 0.02, noise_px: float = 0.3
) -> dict:
    """Plan arguments at +-`noise_px` where the `slipped` tracks at the goal jumped to other
    3-D points `slip_m` away (seen consistently by both cameras, so F does not notice)."""
    rng = np.random.default_rng(seed)
    goal_points = task.points_goal.copy()
    goal_points[slipped] += [0.0, slip_m, 0.0]  # across both cameras' rays
    arguments = task.plan_arguments()
    arguments["goal"] = task.rig.project(goal_points)
    for key in ("initial", "goal", "calibration"):
        arguments[key] = arguments[key] + rng.normal(0.0, noise_px, arguments[key].shape)
    return arguments


def _recon(arguments: dict):
    images = np.stack([arguments["initial"], arguments["goal"]])
    return reconstruct(images, arguments["calibration"])


def test_residuals_vanish_for_the_true_motion_of_exact_images() -> None:
    task = _task(0)
    recon = _recon(task.plan_arguments())
    H = estimate_motion_linear(recon.poses[0], recon.poses[1])
    residuals = outliers.rigid_residuals_px(recon.cameras, recon.images, H[None])
    assert residuals.shape == (task.initial.shape[1],)
    assert np.max(residuals) < 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slipped_tracks_are_singled_out_and_clean_ones_are_not(seed: int) -> None:
    task = _task(seed)
    recon = _recon(_arguments(task, seed, SLIPPED, slip_m=0.1))  # onto the background
    flagged, residuals = outliers.inconsistent_points(recon)
    assert np.flatnonzero(flagged).tolist() == SLIPPED
    assert np.all(residuals[SLIPPED] > 10.0)
    clean, _ = outliers.inconsistent_points(_recon(_arguments(task, seed, [])))
    assert not clean.any()


def test_few_points_or_many_inconsistent_ones_single_out_none() -> None:
    task = random_task(np.random.default_rng(3), num_points=6)
    flagged, _ = outliers.inconsistent_points(_recon(_arguments(task, 3, [1])))
    assert not flagged.any()  # below MIN_POINTS
    task = _task(0)
    many = list(range(1, 8))  # 7 of 20: more than MAX_OUTLIER_FRACTION
    flagged, _ = outliers.inconsistent_points(_recon(_arguments(task, 0, many)))
    assert not flagged.any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_plan_leaves_slipped_tracks_out_and_names_them(seed: int, monkeypatch) -> None:
    """The slipped tracks are named (a hard task may name one or two good ones with them),
    a clean task's none, and every point still gets its views."""
    task = _task(seed)
    arguments = _arguments(task, seed, SLIPPED)
    plan = plan_trajectory(**arguments)
    clean = plan_trajectory(**_arguments(task, seed, []))
    named = [w for w in plan.warnings if "do not move rigidly" in w]
    assert len(named) == 1
    listed = {
        int(i) for i in named[0].split(" do not")[0].removeprefix("gripper points ").split(",")
    }
    assert set(SLIPPED) <= listed and len(listed) <= len(SLIPPED) + 2
    assert not any("do not move rigidly" in w for w in clean.warnings)
    assert plan.views.shape == (7, 2, 20, 2)
    monkeypatch.setattr(outliers, "MAX_OUTLIER_FRACTION", 0.0)  # no point is left out
    bent = plan_trajectory(**arguments)
    assert not any("do not move rigidly" in w for w in bent.warnings)
