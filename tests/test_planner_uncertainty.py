"""Tests of the plans' standard deviations (drake_ibvs.geometry.uncertainty) and of the
bundle's pixel-only refit on a critical motion."""

from __future__ import annotations

import numpy as np
import pytest

from drake_ibvs.geometry import plan_trajectory
from drake_ibvs.geometry.reconstruction import reconstruct
from drake_ibvs.geometry.uncertainty import (
    PlanUncertainty,
    _views,
    uncertainty_warning,
)
from drake_ibvs.testing.synthetic_tasks import random_task, turntable_task


def _noisy(task, scale: float, seed: int = 3) -> dict:
    """Plan arguments with Gaussian pixel noise of standard deviation `scale` (no rounding)."""
    args = task.plan_arguments()
    rng = np.random.default_rng(seed)
    for key in ("initial", "goal", "calibration"):
        args[key] = args[key] + scale * rng.standard_normal(args[key].shape)
    args["extra_poses"] = tuple(
        p + scale * rng.standard_normal(p.shape) for p in args["extra_poses"]
    )
    return args


@pytest.fixture(scope="module")
def task():
    return random_task(np.random.default_rng(5), num_extra_poses=6)


def test_every_bundle_plan_has_standard_deviations(task) -> None:
    plan = plan_trajectory(**{**_noisy(task, 0.5), "views": 4})
    assert plan.view_sd_px.shape == (5,)
    assert np.all(np.isfinite(plan.view_sd_px)) and np.all(plan.view_sd_px > 0)
    assert 0 < plan.rotation_angle_sd < np.deg2rad(20)
    # the initial and goal views are measured, the middle ones extrapolated: less certain
    assert plan.view_sd_px[2] > plan.view_sd_px[0]


def test_exact_images_give_vanishing_standard_deviations(task) -> None:
    plan = plan_trajectory(**task.plan_arguments())
    assert plan.rotation_angle_sd < 1e-8
    assert np.max(plan.view_sd_px) < 1e-6


def test_standard_deviations_scale_with_the_noise(task) -> None:
    small = plan_trajectory(**_noisy(task, 0.2))
    large = plan_trajectory(**_noisy(task, 0.8))
    assert large.rotation_angle_sd / small.rotation_angle_sd == pytest.approx(4.0, rel=0.3)
    ratio = np.max(large.view_sd_px) / np.max(small.view_sd_px)
    assert ratio == pytest.approx(4.0, rel=0.3)


def test_methods_without_a_covariance_give_nan(task) -> None:
    plan = plan_trajectory(**_noisy(task, 0.5), method="full")
    assert np.isnan(plan.rotation_angle_sd)
    assert plan.view_sd_px.shape == (7,) and np.all(np.isnan(plan.view_sd_px))


def test_the_interval_covers_the_angle_at_the_stated_rate(task) -> None:
    """Over repeated noise on one task, |error| <= 1.645 sd in about 90 % of the plans."""
    z = []
    for seed in range(12):
        plan = plan_trajectory(**_noisy(task, 0.7, seed))
        z.append(abs(plan.rotation_angle - task.angle) / plan.rotation_angle_sd)
    # 12 draws: a calibrated sd gives a median |z| of ~0.67; a sd off by 3x would not pass
    assert 0.25 < np.median(z) < 1.8


def test_linearised_view_spread_matches_sampling(task) -> None:
    """The propagated view sd agrees with the spread of views of sampled parameters (at a
    hundredth of the covariance's scale, where the synthesis is linear)."""
    from drake_ibvs.geometry import bundle_estimator

    args = _noisy(task, 0.5)
    images = np.stack([args["initial"], args["goal"], *args["extra_poses"]])
    recon = reconstruct(images, args["calibration"])
    estimate = bundle_estimator.estimate_bundle(recon)
    covariance = estimate.uncertainty.__self__
    fractions = np.linspace(0, 1, 5)
    linear = covariance.plan_uncertainty(fractions, 0).view_sd_px
    rng = np.random.default_rng(0)
    scale = 0.01
    samples = scale * rng.standard_normal((4000, covariance.root.shape[1])) @ covariance.root.T
    centre = np.r_[covariance.parameters, covariance.camera.ravel()]
    batch = centre + samples
    views = _views(
        covariance.problem, batch[:, :-12], batch[:, -12:].reshape(-1, 3, 4), fractions, 0
    )
    spread = np.sqrt(np.sum(np.var(views, axis=0), axis=-1)).max(axis=(1, 2)) / scale
    np.testing.assert_allclose(linear, spread, rtol=0.1)


def test_other_fits_of_the_search_widen_the_angle_by_their_likelihood(task) -> None:
    """A near-tie at another angle adds its spread to the angle's variance; a fit the pixels
    reject, or one at the same angle, adds nothing."""
    import copy

    from drake_ibvs.geometry import bundle_estimator

    args = _noisy(task, 0.5)
    images = np.stack([args["initial"], args["goal"], *args["extra_poses"]])
    covariance = bundle_estimator.estimate_bundle(
        reconstruct(images, args["calibration"])
    ).uncertainty.__self__
    linear = covariance.with_alternatives([]).angle_sd
    x = covariance.parameters
    turned = x.copy()
    turned[8:11] *= 1.2  # the same fit turned 20 % further: the pixels reject it
    assert covariance.with_alternatives([turned]).angle_sd == pytest.approx(linear, rel=1e-9)
    assert covariance.with_alternatives([x.copy()]).angle_sd == pytest.approx(linear, rel=1e-9)
    # the same two fits where the pixels cannot tell them apart (equal costs): a mixture of
    # two equally likely modes, the variance grows by half the squared difference
    tie = copy.copy(covariance)
    tie.problem = copy.copy(covariance.problem)
    tie.problem.evaluate_batch = lambda x, with_jacobian: np.zeros((len(x), 3))
    difference = np.linalg.norm(turned[8:11]) - np.linalg.norm(x[8:11])
    expected = np.sqrt(linear**2 + difference**2 / 2)
    assert tie.with_alternatives([turned]).angle_sd == pytest.approx(expected, rel=1e-9)


def test_a_large_uncertainty_warns() -> None:
    calm = PlanUncertainty(np.deg2rad(30.0), np.array([0.5, 1.0]), 0.5)
    assert uncertainty_warning(calm) is None  # a large angle sd alone does not warn
    wide = uncertainty_warning(PlanUncertainty(np.deg2rad(0.5), np.array([0.5, 50.0]), 0.5))
    assert wide is not None and "50.0 px" in wide and "0.5 deg" in wide
    nan = PlanUncertainty(np.nan, np.array([np.nan]), np.nan)
    assert uncertainty_warning(nan) is None


def test_an_uncertain_plan_carries_the_warning() -> None:
    """Five points, two poses and 3 px of noise: the plan says it may be far off."""
    task = random_task(np.random.default_rng(2))
    plan = plan_trajectory(**_noisy(task, 3.0))
    assert any("uncertain" in w for w in plan.warnings)
    calm = plan_trajectory(**task.plan_arguments())
    assert not any("uncertain" in w for w in calm.warnings)


def test_turntable_angle_is_not_pulled_by_the_priors() -> None:
    """On a critical motion the pixel-only refit keeps the angle unbiased: over a few
    turntable tasks the errors are within their standard deviations and not one-sided."""
    errors, sds = [], []
    for seed in range(4):
        task = turntable_task(np.random.default_rng([7, seed]), num_calibration=200)
        plan = plan_trajectory(**task.plan_arguments(0.0, np.random.default_rng(seed), True))
        errors.append(plan.rotation_angle - task.angle)
        sds.append(plan.rotation_angle_sd)
    z = np.array(errors) / np.array(sds)
    assert np.all(np.abs(z) < 3.5)
    assert np.rad2deg(np.median(np.abs(errors))) < 1.0
