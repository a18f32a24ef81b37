"""Camera priors that the pixels refute are weakened instead of bending the motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drake_ibvs.geometry import bundle_estimator, plan_trajectory
from drake_ibvs.geometry.bundle_adjustment import EuclideanModel
from drake_ibvs.testing.synthetic_tasks import random_rig, random_task, turntable_task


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

    def recording(model, free, covariance=None):
        seen.append(test(model, free, covariance))
        return seen[-1]

    monkeypatch.setattr(bundle_estimator, "prior_conflict", recording)
    return seen


def test_refuted_priors_are_weakened_and_the_angle_is_not_bent(monkeypatch) -> None:
    """Over ten skewed rigs, the test finds the refuted priors on most, and where it does,
    weakening them leaves the angle much closer to the truth than the bent fit."""
    seen = _conflicts(monkeypatch)
    rules = {"PRIOR_CONFLICT_CHI2", "PRIOR_CONFLICT_RATIO", "ANGLE_SHIFT_Z"}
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
    for rule in ("PRIOR_CONFLICT_CHI2", "PRIOR_CONFLICT_RATIO", "ANGLE_SHIFT_Z"):
        monkeypatch.setattr(bundle_estimator, rule, np.inf)
    assert plan_trajectory(**arguments).rotation_angle == plan.rotation_angle


class _Spread:
    """A stand-in for a fit's covariance: the angle's sd with and without the priors."""

    def __init__(self, with_priors: float, without: float):
        self.angle_sd = with_priors
        self._without = without

    def without_priors(self):
        return _Spread(self._without, self._without)


def _turned(model: EuclideanModel, degrees: float) -> EuclideanModel:
    """`model` with its motion a turn by `degrees` about z."""
    c, s = np.cos(np.deg2rad(degrees)), np.sin(np.deg2rad(degrees))
    rotations = np.stack([np.eye(3), [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]])
    return replace(model, rotations=rotations)


def test_the_angle_shift_is_measured_against_the_spread_of_the_difference() -> None:
    """Hausman's variance: the pixel-only angle's less the priors' one, with a floor."""
    prior, free = _turned(_square_model, 20.0), _turned(_square_model, 21.0)
    spread = _Spread(np.deg2rad(0.6), np.deg2rad(1.0))  # the move's sd: 0.8 deg
    assert bundle_estimator.angle_shift_z(prior, free, spread) == pytest.approx(1.25)
    assert bundle_estimator.angle_shift_z(free, prior, spread) == pytest.approx(1.25)
    # priors that do not inform the angle: the floor, a tenth of the pixel-only sd
    uninformative = _Spread(np.deg2rad(1.0), np.deg2rad(1.0))
    assert bundle_estimator.angle_shift_z(prior, free, uninformative) == pytest.approx(10.0)
    assert bundle_estimator.prior_conflict(prior, free, uninformative)
    assert not bundle_estimator.prior_conflict(prior, free, spread)
    assert not bundle_estimator.prior_conflict(prior, free)  # the cost test alone


def test_priors_that_bend_a_critical_motion_are_found_by_the_angle() -> None:
    """A turntable seen by a camera with pixels 1.4 times as tall as wide and its principal
    point up to 80 px off the middle: the priors move the angle along the critical motion's
    flat direction, where the pixels barely pay for it. The cost test misses it; the angle
    test sees a move of 3.5 standard deviations, and the weakened priors' plan is much
    closer to the truth."""
    task = turntable_task(
        np.random.default_rng([11, 14]), aspect=1.4, skew=-0.024, principal_jitter=80.0
    )
    arguments = task.plan_arguments(0.5, np.random.default_rng([12, 14]))
    seen: list[tuple[bool, float]] = []
    test = bundle_estimator.prior_conflict

    def recording(model, free, covariance=None):
        by_cost = free.rms_px < bundle_estimator.conflict_rms(model)
        seen.append((by_cost, bundle_estimator.angle_shift_z(model, free, covariance)))
        return test(model, free, covariance)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(bundle_estimator, "prior_conflict", recording)
        plan = plan_trajectory(**arguments)
        patch.setattr(bundle_estimator, "ANGLE_SHIFT_Z", np.inf)
        bent = plan_trajectory(**arguments)
    (by_cost, z), _ = seen
    assert not by_cost and z > bundle_estimator.ANGLE_SHIFT_Z
    error, bent_error = (abs(p.rotation_angle - task.angle) for p in (plan, bent))
    assert error < 0.7 * bent_error


def test_the_refit_for_the_test_alone_ends_once_the_test_is_decided(monkeypatch) -> None:
    """Two poses of five points: the pixel-only refit drifts down a slow valley for most of
    its steps; where it only serves the test, it ends as soon as the answer is fixed, and
    the answer is the same as after every step."""
    from drake_ibvs.geometry import bundle_adjustment

    steps: list[int] = []
    refit = bundle_adjustment.refit_without_priors

    def counting(model, images, cameras, iterations, done=None):
        def counted(iteration, x, cost):
            steps[-1] = iteration
            return np.zeros(1, bool) if done is None else done(iteration, x, cost)

        steps.append(0)
        return refit(model, images, cameras, iterations, counted)

    monkeypatch.setattr(bundle_estimator, "refit_without_priors", counting)
    seen = _conflicts(monkeypatch)
    decided, full_steps = [], []
    for seed in range(3):
        task = random_task(np.random.default_rng([5, seed]))
        arguments = task.plan_arguments(1.0, np.random.default_rng([6, seed]))
        steps.clear()
        seen.clear()
        plan = plan_trajectory(**arguments)
        decided.append((steps[0], seen[0]))
        with monkeypatch.context() as patch:
            patch.setattr(bundle_estimator, "_ConflictDecided", _Never)
            steps.clear()
            seen.clear()
            full = plan_trajectory(**arguments)
            assert steps[0] >= decided[-1][0] and seen[0] == decided[-1][1]
            full_steps.append(steps[0])
        np.testing.assert_array_equal(plan.views, full.views)
    assert max(step for step, _ in decided) < bundle_estimator.FREE_ITERATIONS / 2
    assert max(full_steps) > bundle_estimator.FREE_ITERATIONS / 2


class _Never:
    """A stopping rule that never stops."""

    def __init__(self, *args):
        pass

    def __call__(self, iteration, x, cost):
        return np.zeros(1, bool)
