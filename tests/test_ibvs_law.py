"""Tests of the pure IBVS law (Park & Chung eqs. 10-12)."""

import numpy as np
import pytest

from drake_ibvs.control import (
    GainSchedule,
    damped_least_squares,
    damped_pseudo_inverse,
    ibvs_joint_velocity,
    joint_velocity_limits,
    scale_to_limits,
)
from drake_ibvs.control.ibvs_law import (
    ibvs_joint_velocity_unchecked,
    ibvs_servo_command,
    joint_rate_bounds,
    saturate_to_joint_rates,
)
from drake_ibvs.errors import DrakeIbvsError

M, N = 5, 6


@pytest.fixture
def J() -> np.ndarray:
    return np.random.default_rng(0).normal(scale=200.0, size=(4 * M, N))


def test_exact_law_for_error_in_range(J):
    dq = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    s_star = np.random.default_rng(1).uniform(0, 300, size=4 * M)
    s = s_star + J @ dq
    q_dot = ibvs_joint_velocity(J, s, s_star, gain=3.0, damping=0.0)
    np.testing.assert_allclose(q_dot, -3.0 * dq, rtol=1e-12)
    # The default damping (1 px/rad) changes a well-conditioned law by < 1e-4.
    q_dot_dls = ibvs_joint_velocity(J, s, s_star, gain=3.0)
    np.testing.assert_allclose(q_dot_dls, -3.0 * dq, rtol=1e-4)


def test_gain_schedule_lowers_the_gain_near_the_goal_only(J):
    schedule = GainSchedule(far=3.75, at_goal=2.0, error_scale_px=10.0)
    assert schedule(0.0) == pytest.approx(2.0)
    assert schedule(10.0) == pytest.approx(3.75 - 1.75 * np.exp(-1.0))
    assert schedule(1e3) == pytest.approx(3.75)
    dq = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    s_star = np.random.default_rng(1).uniform(0, 300, size=4 * M)
    for scale in (1e-3, 1.0, 30.0):  # the error is scaled, the direction kept
        s = s_star + J @ (scale * dq)
        rms = np.sqrt(np.mean((s - s_star) ** 2))
        q_dot = ibvs_joint_velocity(J, s, s_star, gain=schedule, damping=0.0)
        np.testing.assert_allclose(q_dot, -schedule(rms) * scale * dq, rtol=1e-10)
    with pytest.raises(DrakeIbvsError, match="at_goal"):
        GainSchedule(far=3.75, at_goal=0.0, error_scale_px=10.0)
    with pytest.raises(DrakeIbvsError, match="error_scale_px"):
        GainSchedule(far=3.75, at_goal=2.0, error_scale_px=float("nan"))


def test_feedforward_term(J):
    s = np.random.default_rng(2).uniform(0, 300, size=4 * M)
    q_rate = np.array([0.01, 0.02, -0.03, 0.0, 0.05, -0.01])
    q_dot = ibvs_joint_velocity(J, s, s, gain=2.0, s_star_rate=J @ q_rate, damping=0.0)
    np.testing.assert_allclose(q_dot, q_rate, rtol=1e-12, atol=1e-15)
    rate = J @ q_rate
    rate[3] = np.nan  # a non-finite rate entry means no feed-forward on that row
    expected = np.linalg.pinv(J) @ np.nan_to_num(rate)
    q_dot = ibvs_joint_velocity(J, s, s, gain=2.0, s_star_rate=rate, damping=0.0)
    np.testing.assert_allclose(q_dot, expected, rtol=1e-10)


def test_invisible_rows_are_ignored(J):
    rng = np.random.default_rng(3)
    s_star = rng.uniform(0, 300, size=4 * M)
    s = s_star + rng.normal(scale=5.0, size=4 * M)
    invisible = np.zeros(4 * M, dtype=bool)
    invisible[[4, 5, 14, 15]] = True  # left point 3, right point 3
    s_nan = np.where(invisible, np.nan, s)
    q_dot = ibvs_joint_velocity(J, s_nan, s_star, gain=2.0)
    expected = -2.0 * damped_pseudo_inverse(J[~invisible]) @ (s - s_star)[~invisible]
    np.testing.assert_allclose(q_dot, expected, rtol=1e-12)
    assert np.all(np.isfinite(q_dot))
    nothing = ibvs_joint_velocity(J, np.full(4 * M, np.nan), s_star, gain=2.0)
    np.testing.assert_array_equal(nothing, np.zeros(N))


def test_velocity_limit_scales_uniformly(J):
    limits = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    dq = np.array([0.5, -0.2, 0.1, 3.0, -0.1, 0.2])
    s_star = np.zeros(4 * M)
    free = ibvs_joint_velocity(J, J @ dq, s_star, gain=2.0, damping=0.0)
    limited = ibvs_joint_velocity(
        J, J @ dq, s_star, gain=2.0, max_joint_velocity=limits, damping=0.0
    )
    assert np.all(np.abs(limited) <= limits * (1 + 1e-12))
    assert np.isclose(np.abs(limited / limits).max(), 1.0)
    cos = limited @ free / (np.linalg.norm(limited) * np.linalg.norm(free))
    assert cos == pytest.approx(1.0, abs=1e-12)  # same direction
    small = np.full(N, 0.1)
    np.testing.assert_array_equal(scale_to_limits(small, limits), small)  # inside: unchanged
    np.testing.assert_array_equal(scale_to_limits(np.zeros(N), limits), np.zeros(N))


def test_damped_pseudo_inverse(J):
    mu = 30.0
    expected = np.linalg.solve(J.T @ J + mu**2 * np.eye(N), J.T)
    np.testing.assert_allclose(damped_pseudo_inverse(J, mu), expected, rtol=1e-10)
    np.testing.assert_allclose(damped_pseudo_inverse(J, 0.0), np.linalg.pinv(J), rtol=1e-10)
    # Rank-deficient J (joint 6 invisible to the cameras): bounded, no blow-up.
    J_sing = J.copy()
    J_sing[:, 5] = 0.0
    J_sing[:, 4] = J_sing[:, 3]
    pinv = damped_pseudo_inverse(J_sing, 1.0)
    assert np.all(np.isfinite(pinv))
    assert np.linalg.norm(pinv, 2) <= 1.0 / (2 * 1.0) + 1e-12
    np.testing.assert_array_equal(damped_pseudo_inverse(np.zeros((4 * M, N)), 0.0), 0.0)


def test_damped_least_squares_applies_the_damped_pseudo_inverse(J):
    b = np.random.default_rng(3).normal(size=J.shape[0]) * 10.0
    for mu in (1.0, 30.0, 0.0):
        np.testing.assert_allclose(
            damped_least_squares(J, b, mu), damped_pseudo_inverse(J, mu) @ b, rtol=1e-9
        )
    # Rank-deficient J: the damped solve stays bounded and equals the SVD form.
    J_sing = J.copy()
    J_sing[:, 5] = 0.0
    J_sing[:, 4] = J_sing[:, 3]
    x = damped_least_squares(J_sing, b, 1.0)
    np.testing.assert_allclose(x, damped_pseudo_inverse(J_sing, 1.0) @ b, rtol=1e-8, atol=1e-12)
    assert x[5] == 0.0 and x[4] == pytest.approx(x[3])
    with pytest.raises(DrakeIbvsError, match="damping"):
        damped_least_squares(J, b, -1.0)


def test_per_period_law_drops_unusable_rows(J):
    """The controller's kernel (no argument checks) against eq. 12 written out: the damped
    pseudo-inverse of the usable rows, NaN feed-forward entries as 0, uniform limit scaling."""
    rng = np.random.default_rng(5)
    s_star = rng.uniform(50.0, 250.0, size=4 * M)
    s = s_star + rng.normal(scale=20.0, size=4 * M)
    rate = rng.normal(scale=5.0, size=4 * M)
    limits = joint_velocity_limits([0.01, 0.01, 0.01, 0.02, 0.02, 0.02], N)
    s_hidden, rate_hidden, J_hidden = s.copy(), rate.copy(), J.copy()
    s_hidden[4:6] = np.nan
    rate_hidden[9] = np.nan
    J_hidden[13, 2] = np.inf
    rows = np.ones(4 * M, dtype=bool)
    rows[[4, 5, 13]] = False
    for J_in, s_in, rate_in, used in (
        (J, s, rate, slice(None)),
        (J_hidden, s_hidden, rate_hidden, rows),
    ):
        error = (s_in - s_star)[used]
        for gain in (2.0, GainSchedule(3.75, 2.0, 10.0)):
            lam = gain if isinstance(gain, float) else gain(np.sqrt(np.mean(error**2)))
            desired = -lam * error + np.nan_to_num(rate_in[used], nan=0.0)
            q_dot = damped_pseudo_inverse(J_in[used], 1.0) @ desired
            expected = q_dot * min(1.0, np.min(limits / np.abs(q_dot)))
            got = ibvs_joint_velocity_unchecked(J_in, s_in, s_star, gain, rate_in, limits, 1.0)
            np.testing.assert_allclose(got, expected, rtol=1e-9)
            assert np.all(np.abs(got) <= limits * (1 + 1e-12))
            assert np.any(np.isclose(np.abs(got), limits, rtol=1e-12))  # a limit binds


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gain": 0.0},
        {"gain": -1.0},
        {"damping": -1.0},
        {"max_joint_velocity": [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]},
        {"max_joint_velocity": [1.0, 1.0]},
        {"s_star_rate": np.zeros(3)},
    ],
)
def test_bad_parameters_raise(J, kwargs):
    args = {"gain": 2.0, **kwargs}
    with pytest.raises(DrakeIbvsError):
        ibvs_joint_velocity(J, np.zeros(4 * M), np.ones(4 * M), **args)


def test_shape_mismatch_raises(J):
    with pytest.raises(DrakeIbvsError):
        ibvs_joint_velocity(J, np.zeros(4 * M + 1), np.zeros(4 * M + 1), gain=1.0)


def test_joint_rate_bounds_keep_the_next_position_inside_the_margin():
    limits = np.array([[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]])
    q = np.array([0.0, 0.94, 1.2])  # inside; near the upper margin; beyond the upper limit
    lower, upper = joint_rate_bounds(q, limits, 0.05, 0.1)
    np.testing.assert_allclose(q + 0.1 * upper, [0.95, 0.95, 1.2])  # the last may only stay
    np.testing.assert_allclose(q + 0.1 * lower, [-0.95, -0.95, -0.95])
    assert np.all(lower <= 0.0) and np.all(upper >= 0.0)


def test_saturation_holds_a_joint_at_its_bound_and_resolves_the_others():
    rng = np.random.default_rng(0)
    J = rng.normal(scale=100.0, size=(20, 6))
    b = rng.normal(scale=50.0, size=20)
    q_dot = damped_least_squares(J, b, 0.0)
    lower, upper = np.full(6, -np.inf), np.full(6, np.inf)
    same, bound = saturate_to_joint_rates(J, b, q_dot, lower, upper, 0.0)
    np.testing.assert_array_equal(same, q_dot)
    assert not bound.any()
    joint = int(np.argmax(np.abs(q_dot)))
    cap = 0.5 * abs(q_dot[joint])
    lower[joint], upper[joint] = -cap, cap
    limited, bound = saturate_to_joint_rates(J, b, q_dot, lower, upper, 0.0)
    assert bound.tolist() == [i == joint for i in range(6)]
    assert limited[joint] == pytest.approx(np.sign(q_dot[joint]) * cap)
    free = np.arange(6) != joint
    expected = np.linalg.lstsq(J[:, free], b - J[:, joint] * limited[joint], rcond=None)[0]
    np.testing.assert_allclose(limited[free], expected, rtol=1e-9)


def test_servo_command_without_bounds_is_the_plain_law():
    rng = np.random.default_rng(1)
    J = rng.normal(scale=100.0, size=(20, 6))
    s, s_star, rate = rng.uniform(0, 300, size=(3, 20))
    s[4:6] = np.nan
    limits = np.array([1.0, 1, 1, 2, 2, 2])
    plain = ibvs_joint_velocity_unchecked(J, s, s_star, 2.0, rate, limits, 1.0)
    command = ibvs_servo_command(J, s, s_star, 2.0, rate, limits, 1.0, singular_values=True)
    np.testing.assert_allclose(command.q_dot, plain, rtol=1e-12)
    rows = np.isfinite(s)
    expected_sigma = np.linalg.svd(J[rows], compute_uv=False)[-1]
    assert command.min_singular_value == pytest.approx(expected_sigma)
    assert not command.limited.any()
