"""Tests of the time parameterisation of planned image paths (drake_ibvs.control.timing)."""

import numpy as np
import pytest

from drake_ibvs.control.timing import (
    DEFAULT_MIN_DURATION,
    DEFAULT_PEAK_FEATURE_SPEED,
    MIN_JERK_PEAK_RATE,
    ImageTrajectory,
    feature_path_lengths,
    image_path_length,
    min_jerk,
    min_jerk_fraction,
    trajectory_duration,
)
from drake_ibvs.errors import DrakeIbvsError

M = 5
RNG = np.random.default_rng(7)


def smooth_path(fractions: np.ndarray) -> np.ndarray:
    """(K, 4M) a smooth nonlinear path of 4M features through sigma."""
    phase = np.linspace(0.0, 1.0, 4 * M)
    f = fractions[:, None]
    return 100.0 + 80.0 * f + 15.0 * np.sin(3.0 * f + phase) + 5.0 * f**3 * phase


def test_min_jerk_endpoints_and_derivatives() -> None:
    sigma, rate, accel = min_jerk(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(sigma, [0.0, 1.0])
    np.testing.assert_array_equal(rate, [0.0, 0.0])
    np.testing.assert_array_equal(accel, [0.0, 0.0])
    # clipped outside [0, 1]
    sigma, rate, accel = min_jerk(np.array([-1.0, 2.0]))
    np.testing.assert_array_equal(sigma, [0.0, 1.0])
    np.testing.assert_array_equal(rate, [0.0, 0.0])
    # midpoint and peak rate
    sigma, rate, accel = min_jerk(0.5)
    assert sigma == 0.5 and rate == pytest.approx(MIN_JERK_PEAK_RATE) and accel == 0.0
    u = np.linspace(0.0, 1.0, 10001)
    assert np.max(min_jerk(u)[1]) == pytest.approx(MIN_JERK_PEAK_RATE)
    # monotone, derivatives match finite differences
    s, r, a = min_jerk(u)
    assert np.all(np.diff(s) >= 0.0)
    np.testing.assert_allclose(np.gradient(s, u), r, atol=1e-6)
    np.testing.assert_allclose(np.gradient(r, u)[1:-1], a[1:-1], atol=1e-6)


def test_min_jerk_fraction_time_scaling() -> None:
    t = np.array([1.0, 2.0, 3.0, 4.0, 6.0])
    sigma, sigma_dot = min_jerk_fraction(t, t0=2.0, duration=2.0)
    np.testing.assert_allclose(sigma, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(sigma_dot, [0.0, 0.0, MIN_JERK_PEAK_RATE / 2.0, 0.0, 0.0])
    with pytest.raises(DrakeIbvsError):
        min_jerk_fraction(0.0, 0.0, 0.0)


def test_path_length_and_duration_rule() -> None:
    # left point 0 moves 30 px right then 40 px down: length 70; everything else still
    samples = np.zeros((3, 2, M, 2))
    samples[1, 0, 0] = [30.0, 0.0]
    samples[2, 0, 0] = [30.0, 40.0]
    samples[:, 1, 2] = [[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]]  # right point 2: length 10
    lengths = feature_path_lengths(samples)
    assert lengths.shape == (2 * M,)
    assert lengths[0] == pytest.approx(70.0) and lengths[M + 2] == pytest.approx(10.0)
    assert image_path_length(samples.reshape(3, -1)) == pytest.approx(70.0)

    assert DEFAULT_PEAK_FEATURE_SPEED == 40.0 and DEFAULT_MIN_DURATION == 5.0
    assert trajectory_duration(200.0) == pytest.approx(1.875 * 200.0 / 40.0)
    assert trajectory_duration(200.0, 50.0, 1.0) == pytest.approx(7.5)
    assert trajectory_duration(10.0) == DEFAULT_MIN_DURATION
    assert trajectory_duration(0.0, 40.0, 2.0) == 2.0
    for bad in [(-1.0, 40.0, 5.0), (10.0, 0.0, 5.0), (10.0, 40.0, 0.0)]:
        with pytest.raises(DrakeIbvsError):
            trajectory_duration(*bad)


def test_trajectory_spline_exact_at_table_and_duration() -> None:
    fractions = np.linspace(0.0, 1.0, 101)
    table = smooth_path(fractions)
    traj = ImageTrajectory(fractions, table, table[0], table[-1], t0=1.0)
    assert traj.duration == pytest.approx(
        trajectory_duration(image_path_length(table), DEFAULT_PEAK_FEATURE_SPEED)
    )
    assert traj.t_end == pytest.approx(1.0 + traj.duration)
    np.testing.assert_allclose(traj.at_fraction(fractions), table, atol=1e-10)
    # between the table points the spline follows the smooth path closely
    fine = np.linspace(0.0, 1.0, 1001)
    np.testing.assert_allclose(traj.at_fraction(fine), smooth_path(fine), atol=1e-5)
    # the rule's nominal peak speed is reached within the path's non-uniformity
    assert traj.peak_feature_speed() == pytest.approx(DEFAULT_PEAK_FEATURE_SPEED, rel=0.3)
    # time parameterisation
    t_half = traj.t0 + traj.duration / 2.0
    np.testing.assert_allclose(traj.value(t_half), smooth_path(np.array([0.5]))[0], atol=1e-9)
    values = traj.value(np.array([0.0, traj.t0, traj.t_end, traj.t_end + 3.0]))
    assert values.shape == (4, 4 * M)
    np.testing.assert_array_equal(values[:2], [table[0], table[0]])
    np.testing.assert_array_equal(values[2:], [table[-1], table[-1]])
    rates = traj.rate(np.array([0.0, traj.t0, traj.t_end, traj.t_end + 3.0]))
    np.testing.assert_array_equal(rates, np.zeros((4, 4 * M)))


def test_endpoint_correction_exact() -> None:
    fractions = np.linspace(0.0, 1.0, 51)
    table = smooth_path(fractions)
    s_initial = table[0] + RNG.uniform(-3.0, 3.0, 4 * M)
    s_goal = table[-1] + RNG.uniform(-3.0, 3.0, 4 * M)
    traj = ImageTrajectory(fractions, table.reshape(51, 2, M, 2), s_initial, s_goal, t0=0.5)
    np.testing.assert_array_equal(traj.value(traj.t0), s_initial)
    np.testing.assert_array_equal(traj.value(traj.t_end), s_goal)
    np.testing.assert_array_equal(traj.value(traj.t0 - 1.0), s_initial)
    np.testing.assert_array_equal(traj.value(traj.t_end + 1.0), s_goal)
    d0, d1 = traj.endpoint_offsets
    np.testing.assert_allclose(d0, s_initial - table[0])
    np.testing.assert_allclose(d1, s_goal - table[-1])
    # the correction is the linear blend of the end offsets, at every fraction
    sigma = np.linspace(0.0, 1.0, 37)
    expected = traj.at_fraction(sigma)
    raw = ImageTrajectory(fractions, table, table[0], table[-1]).at_fraction(sigma)
    np.testing.assert_allclose(
        expected, raw + (1 - sigma)[:, None] * d0 + sigma[:, None] * d1, atol=1e-9
    )


def test_rate_matches_finite_difference() -> None:
    fractions = np.linspace(0.0, 1.0, 101)
    table = smooth_path(fractions)
    traj = ImageTrajectory(fractions, table, table[0] + 1.0, table[-1] - 2.0, t0=2.0)
    times = np.linspace(traj.t0 - 0.5, traj.t_end + 0.5, 4001)
    h = 1e-5
    numeric = (traj.value(times + h) - traj.value(times - h)) / (2.0 * h)
    np.testing.assert_allclose(traj.rate(times), numeric, atol=1e-5)
    # ds*/dt is continuous: no jump between neighbouring times anywhere
    rates = traj.rate(times)
    assert np.max(np.abs(np.diff(rates, axis=0))) < 0.1


def test_scalar_evaluation_matches_vector_evaluation() -> None:
    """value(t) / rate(t) for one time (the closed loop's fast path) agree with the vectorised
    spline evaluation, including the ends, the table's knots and outside [t0, t0 + T]."""
    fractions = np.linspace(0.0, 1.0, 101)
    table = smooth_path(fractions)
    traj = ImageTrajectory(fractions, table, table[0] + 1.0, table[-1] - 2.0, t0=2.0)
    knots = traj.t0 + traj.duration * np.array([0.0, 0.01, 0.5, 0.99, 1.0])
    times = np.concatenate(
        [RNG.uniform(traj.t0 - 1.0, traj.t_end + 1.0, 200), knots, [traj.t0 - 1e-12]]
    )
    values, rates = traj.value(times), traj.rate(times)
    for t, v, r in zip(times, values, rates, strict=True):
        np.testing.assert_allclose(traj.value(float(t)), v, rtol=0, atol=1e-9)
        np.testing.assert_allclose(traj.rate(float(t)), r, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(traj.value(traj.t0 - 1.0), traj.s_initial)
    np.testing.assert_array_equal(traj.value(traj.t_end + 1.0), traj.s_goal)
    np.testing.assert_array_equal(traj.rate(traj.t_end + 1.0), np.zeros(4 * M))
    # the returned arrays are copies: changing one does not change the trajectory
    traj.value(traj.t_end + 1.0)[:] = 0.0
    np.testing.assert_array_equal(traj.value(traj.t_end + 1.0), traj.s_goal)


def test_fixed_duration_and_validation() -> None:
    fractions = np.linspace(0.0, 1.0, 11)
    table = smooth_path(fractions)
    traj = ImageTrajectory(fractions, table, table[0], table[-1], duration=3.0)
    assert traj.duration == 3.0 and traj.num_features == 4 * M
    with pytest.raises(DrakeIbvsError):
        ImageTrajectory(fractions[::-1], table, table[0], table[-1])
    with pytest.raises(DrakeIbvsError):
        ImageTrajectory(fractions, table[:-1], table[0], table[-1])
    with pytest.raises(DrakeIbvsError):
        ImageTrajectory(fractions, table, np.full(4 * M, np.nan), table[-1])
    with pytest.raises(DrakeIbvsError):
        ImageTrajectory(fractions, table, table[0, :-1], table[-1])
    with pytest.raises(DrakeIbvsError):
        traj.at_fraction(1.5)
