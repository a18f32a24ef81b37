"""Camera priors that the pixels refute are weakened instead of bending the motion."""

from __future__ import annotations

import numpy as np
import pytest

from drake_ibvs.geometry import bundle_estimator, plan_trajectory
from drake_ibvs.testing.synthetic_tasks import random_rig, random_task


def _skewed_task(seed: int):
    """Two poses of 20 points seen by cameras far from square pixels: aspect up to +-35 %,
    skew up to 60 px, principal point up to 80 px off the middle."""
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, aspect_jitter=0.35, skew_jitter=60.0, principal_jitter=80.0)
    task = random_task(rng, num_points=20, rig=rig)
    return task, task.plan_arguments(0.3, np.random.default_rng(seed))


def _conflicts(monkeypatch) -> list[bool]:
    """Record every prior-conflict test the bundle estimator makes."""
    seen: list[bool] = []
    test = bundle_estimator.prior_conflict

    def recording(model, free):
        seen.append(test(model, free))
        return seen[-1]

    monkeypatch.setattr(bundle_estimator, "prior_conflict", recording)
    return seen


@pytest.mark.parametrize("seed", [3, 9])  # of seeds 3-11, those whose priors the pixels refute
def test_refuted_priors_are_weakened_and_the_angle_is_not_bent(seed: int, monkeypatch) -> None:
    task, arguments = _skewed_task(seed)
    seen = _conflicts(monkeypatch)
    plan = plan_trajectory(**arguments)
    assert seen == [True]
    monkeypatch.setattr(bundle_estimator, "PRIOR_CONFLICT_RATIO", np.inf)
    bent = plan_trajectory(**arguments)
    error, bent_error = (abs(p.rotation_angle - task.angle) for p in (plan, bent))
    assert np.rad2deg(error) < 1.0
    assert error < 0.6 * bent_error


def test_priors_that_fit_are_kept(monkeypatch) -> None:
    """Square-pixel cameras: the priors' fit explains the pixels as well as the pixel-only
    refit, so the priors stay and the plan is the same as without the test."""
    task = random_task(np.random.default_rng(4))
    arguments = task.plan_arguments(0.5, np.random.default_rng(4))
    seen = _conflicts(monkeypatch)
    plan = plan_trajectory(**arguments)
    assert seen == [False]
    monkeypatch.setattr(bundle_estimator, "PRIOR_CONFLICT_RATIO", np.inf)
    assert plan_trajectory(**arguments).rotation_angle == plan.rotation_angle
