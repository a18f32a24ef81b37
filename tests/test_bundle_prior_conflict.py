"""Camera priors that the pixels refute are weakened instead of bending the motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from drake_ibvs.geometry import bundle_estimator, plan_trajectory
from drake_ibvs.geometry.bundle_adjustment import EuclideanModel
from drake_ibvs.testing.synthetic_tasks import random_rig, random_task


def _skewed_task(seed: int):
    """Two poses of 20 points seen by cameras far from square pixels: aspect up to +-35 %,
    skew up to 60 px, principal point up to 80 px off the middle."""
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, aspect_jitter=0.35, skew_jitter=60.0, principal_jitter=80.0)
    task = random_task(rng, num_points=20, rig=rig)
    return task, task.plan_arguments(0.3, np.random.default_rng(seed))


_square_model = EuclideanModel(
    K=np.diag([400.0, 400.0, 1.0]),
    v=np.zeros(3),
    rotations=np.stack([np.eye(3), np.eye(3)]),
    translations=np.zeros((2, 3)),
    points=np.zeros((5, 3)),
    rms_px=1.0,
)


def _conflicts(monkeypatch) -> list[bool]:
    """Record every prior-conflict test the bundle estimator makes."""
    seen: list[bool] = []
    test = bundle_estimator.prior_conflict

    def recording(model, free):
        seen.append(test(model, free))
        return seen[-1]

    monkeypatch.setattr(bundle_estimator, "prior_conflict", recording)
    return seen


def test_refuted_priors_are_weakened_and_the_angle_is_not_bent(monkeypatch) -> None:
    """Over ten skewed rigs, the test finds the refuted priors on most, and where it does,
    weakening them leaves the angle much closer to the truth than the bent fit."""
    seen = _conflicts(monkeypatch)
    rules = {"PRIOR_CONFLICT_CHI2", "PRIOR_CONFLICT_RATIO"}
    defaults = {rule: getattr(bundle_estimator, rule) for rule in rules}
    errors = []  # (with the test, without) where the test fired
    for seed in range(3, 13):
        task, arguments = _skewed_task(seed)
        for rule, value in defaults.items():
            monkeypatch.setattr(bundle_estimator, rule, value)
        seen.clear()
        plan = plan_trajectory(**arguments)
        if seen != [True]:
            continue
        for rule in rules:
            monkeypatch.setattr(bundle_estimator, rule, np.inf)
        bent = plan_trajectory(**arguments)
        errors.append([abs(p.rotation_angle - task.angle) for p in (plan, bent)])
    assert len(errors) >= 5
    weakened, bent = np.rad2deg(np.mean(errors, axis=0))
    assert weakened < 0.7 * bent


def test_the_conflict_is_measured_in_noise_variances_not_in_an_rms_ratio() -> None:
    """The same RMS ratio is noise with 5 points and a conflict with 40; with few points a
    large ratio counts too; the test does not depend on the pixels' scale."""

    def model(num_points: int, rms: float):
        return replace(_square_model, points=np.zeros((num_points, 3)), rms_px=rms)

    for scale in (0.1, 1.0, 10.0):
        assert not bundle_estimator.prior_conflict(model(5, 1.3 * scale), model(5, scale))
        assert bundle_estimator.prior_conflict(model(40, 1.3 * scale), model(40, scale))
        assert not bundle_estimator.prior_conflict(model(40, 1.02 * scale), model(40, scale))
        # with five points an RMS ratio above 1.5 counts as well (17 variances: the ratio)
        assert bundle_estimator.prior_conflict(model(5, 1.6 * scale), model(5, scale))


def test_priors_that_fit_are_kept(monkeypatch) -> None:
    """Square-pixel cameras: the priors' fit explains the pixels as well as the pixel-only
    refit, so the priors stay and the plan is the same as without the test."""
    task = random_task(np.random.default_rng(4))
    arguments = task.plan_arguments(0.5, np.random.default_rng(4))
    seen = _conflicts(monkeypatch)
    plan = plan_trajectory(**arguments)
    assert seen == [False]
    monkeypatch.setattr(bundle_estimator, "PRIOR_CONFLICT_CHI2", np.inf)
    monkeypatch.setattr(bundle_estimator, "PRIOR_CONFLICT_RATIO", np.inf)
    assert plan_trajectory(**arguments).rotation_angle == plan.rotation_angle
