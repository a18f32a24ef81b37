"""Tests of the pure Jacobian updates (Broyden, RLS with forgetting) and exploration schedule."""

import numpy as np
import pytest

from drake_ibvs.control import ExplorationSchedule, broyden_update, rls_update
from drake_ibvs.control.jacobian_update import gate_innovations
from drake_ibvs.errors import DrakeIbvsError

M, N = 5, 6


def true_jacobian(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=200.0, size=(4 * M, N))


def exploration_steps(schedule: ExplorationSchedule) -> np.ndarray:
    """(2N, N) joint increments of the schedule, one per period."""
    times = np.arange(2 * schedule.num_joints) * schedule.period
    return np.array([schedule.command(t) * schedule.period for t in times])


# ---------------------------------------------------------------------------------------------
# Broyden
# ---------------------------------------------------------------------------------------------


def test_broyden_fills_columns_from_zero_with_orthogonal_steps():
    J_true = true_jacobian()
    J = np.zeros_like(J_true)
    for dq in exploration_steps(ExplorationSchedule(amplitude_rad=0.1)):
        J = broyden_update(J, J_true @ dq, dq)
    np.testing.assert_allclose(J, J_true, rtol=0, atol=1e-9 * np.abs(J_true).max())


def test_broyden_secant_condition_and_rank_one_change():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(4 * M, N))
    dq = rng.normal(scale=0.05, size=N)
    ds = rng.normal(size=4 * M)
    J_new = broyden_update(J, ds, dq)
    np.testing.assert_allclose(J_new @ dq, ds, atol=1e-12)
    v = rng.normal(size=N)
    v -= (v @ dq) / (dq @ dq) * dq  # orthogonal to dq: J unchanged along v
    np.testing.assert_allclose(J_new @ v, J @ v, atol=1e-12)
    half = broyden_update(J, ds, dq, alpha=0.5)
    np.testing.assert_allclose(half, 0.5 * (J + J_new), atol=1e-12)


def test_broyden_and_rls_leave_invisible_rows_unchanged():
    rng = np.random.default_rng(2)
    J = rng.normal(size=(4 * M, N))
    P = np.eye(N)
    dq = rng.normal(scale=0.05, size=N)
    ds = rng.normal(size=4 * M)
    ds[[0, 1, 12, 13]] = np.nan  # left point 1 and right point 2 invisible in a sample
    visible = np.isfinite(ds)
    for J_new in (broyden_update(J, ds, dq), rls_update(J, P, ds, dq, 0.9)[0]):
        np.testing.assert_array_equal(J_new[~visible], J[~visible])
        assert np.all(np.abs(J_new[visible] - J[visible]).max(axis=1) > 0)
        assert np.all(np.isfinite(J_new))


def test_updates_skip_without_excitation():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(4 * M, N))
    P = 2.0 * np.eye(N)
    ds = rng.normal(size=4 * M)
    dq = np.full(N, 1e-6)
    assert broyden_update(J, ds, dq, min_step=1e-4) is J
    J_new, P_new = rls_update(J, P, ds, dq, 0.9, min_step=1e-4)
    assert J_new is J and P_new is P
    all_nan = np.full(4 * M, np.nan)
    assert broyden_update(J, all_nan, np.ones(N)) is J


# ---------------------------------------------------------------------------------------------
# RLS
# ---------------------------------------------------------------------------------------------


def test_rls_from_large_covariance_recovers_finite_difference_columns():
    J_true = true_jacobian(4)
    J, P = np.zeros_like(J_true), 1e13 * np.eye(N)
    for dq in exploration_steps(ExplorationSchedule(amplitude_rad=0.1)):
        J, P = rls_update(J, P, J_true @ dq, dq, 0.95, max_covariance=1e13)
    np.testing.assert_allclose(J, J_true, rtol=0, atol=1e-9 * np.abs(J_true).max())
    assert np.all(np.linalg.eigvalsh(P) > 0)


@pytest.mark.parametrize("rho", [1.0, 0.9])
def test_rls_equals_weighted_batch_least_squares(rho):
    """J_K = (rho^K J0 / p0 + sum_j w_j ds_j dq_j^T) (rho^K I / p0 + sum_j w_j dq_j dq_j^T)^-1,
    w_j = rho^(K-j): RLS is exactly exponentially weighted least squares with a prior."""
    rng = np.random.default_rng(5)
    K, p0 = 40, 10.0
    J0 = rng.normal(size=(4 * M, N))
    dqs = rng.normal(scale=0.05, size=(K, N))
    dss = rng.normal(scale=10.0, size=(K, 4 * M))
    J, P = J0, p0 * np.eye(N)
    for ds, dq in zip(dss, dqs, strict=True):
        J, P = rls_update(J, P, ds, dq, rho, max_covariance=None)
    w = rho ** (K - 1 - np.arange(K))  # (K,)
    info = rho**K * np.eye(N) / p0 + (dqs.T * w) @ dqs
    J_batch = (rho**K * J0 / p0 + (dss.T * w) @ dqs) @ np.linalg.inv(info)
    np.testing.assert_allclose(P, np.linalg.inv(info), rtol=1e-9)
    np.testing.assert_allclose(J, J_batch, rtol=1e-8, atol=1e-8)


def test_rls_forgetting_tracks_a_slowly_changing_jacobian():
    rng = np.random.default_rng(6)
    J_start = true_jacobian(7)
    drift = rng.normal(scale=2.0, size=J_start.shape)  # pixels/rad per step
    K = 150
    estimates = {}
    for rho in (1.0, 0.9):
        J, P = np.zeros_like(J_start), 1e6 * np.eye(N)
        step_rng = np.random.default_rng(8)
        for k in range(K):
            dq = step_rng.normal(scale=0.02, size=N)
            J, P = rls_update(J, P, (J_start + k * drift) @ dq, dq, rho)
        estimates[rho] = np.linalg.norm(J - (J_start + (K - 1) * drift))
    assert estimates[0.9] < 0.2 * estimates[1.0]


def test_rls_covariance_is_capped_without_excitation():
    """Repeated motion of one joint with rho < 1: the unexcited directions stop at the cap."""
    J_true = true_jacobian(9)
    J, P = np.zeros_like(J_true), 1e3 * np.eye(N)
    dq = np.zeros(N)
    dq[2] = 0.01
    for k in range(300):
        J, P = rls_update(J, P, J_true @ (dq * (-1) ** k), dq * (-1) ** k, 0.8, max_covariance=1e3)
    eig = np.linalg.eigvalsh(P)
    np.testing.assert_allclose(P, P.T, atol=0)
    assert eig.max() <= 1e3 * (1 + 1e-12) and eig.min() > 0
    np.testing.assert_allclose(J[:, 2], J_true[:, 2], rtol=1e-9)


def _clipped_by_eigendecomposition(P: np.ndarray, low: float, high: float) -> np.ndarray:
    values, vectors = np.linalg.eigh(P)
    return (vectors * np.clip(values, low, high)) @ vectors.T


@pytest.mark.parametrize("seed", range(4))
def test_rls_covariance_clip_matches_the_eigendecomposition(seed):
    """Inside the bounds P is kept as it is; past either bound it is the clipped spectrum."""
    rng = np.random.default_rng(seed)
    J_true = true_jacobian(seed)
    A = rng.normal(size=(N, N))
    P = A @ A.T + 0.5 * np.eye(N)  # eigenvalues in ~[0.5, 30]
    dq = rng.normal(scale=0.1, size=N)
    ds = J_true @ dq
    _, inside = rls_update(J_true, P, ds, dq, 0.9, max_covariance=1e3, min_covariance=1e-9)
    P_dq = P @ dq
    expected = (P - np.outer(P_dq, P_dq) / (0.9 + dq @ P_dq)) / 0.9
    np.testing.assert_allclose(inside, 0.5 * (expected + expected.T), rtol=1e-12)
    eig = np.linalg.eigvalsh(inside)
    for low, high in ((eig[2], 1e3), (1e-9, eig[3]), (eig[1], eig[4])):
        _, clipped = rls_update(J_true, P, ds, dq, 0.9, max_covariance=high, min_covariance=low)
        np.testing.assert_allclose(
            clipped, _clipped_by_eigendecomposition(inside, low, high), rtol=1e-10, atol=1e-12
        )
        assert np.linalg.eigvalsh(clipped).min() >= low * (1 - 1e-9)
        assert np.linalg.eigvalsh(clipped).max() <= high * (1 + 1e-9)


@pytest.mark.parametrize(
    "call",
    [
        lambda J, P, ds, dq: rls_update(J, P, ds, dq, forgetting=0.0),
        lambda J, P, ds, dq: rls_update(J, P, ds, dq, forgetting=1.5),
        lambda J, P, ds, dq: rls_update(J, np.eye(N + 1), ds, dq),
        lambda J, P, ds, dq: rls_update(J, P, ds, dq, max_covariance=1e-12),
        lambda J, P, ds, dq: broyden_update(J, ds, dq, alpha=0.0),
        lambda J, P, ds, dq: broyden_update(J, ds[:-1], dq),
        lambda J, P, ds, dq: broyden_update(J, ds, dq[:-1]),
        lambda J, P, ds, dq: broyden_update(J.ravel(), ds, dq),
    ],
)
def test_bad_parameters_raise(call):
    with pytest.raises(DrakeIbvsError):
        call(np.zeros((4 * M, N)), np.eye(N), np.ones(4 * M), np.ones(N))


# ---------------------------------------------------------------------------------------------
# Exploration schedule
# ---------------------------------------------------------------------------------------------


def test_exploration_schedule_out_and_back():
    schedule = ExplorationSchedule(amplitude_rad=0.15, period=0.1, num_joints=6)
    assert schedule.duration == pytest.approx(1.2)
    times = np.arange(12) * 0.1  # floating-point k * T, as the simulator produces them
    commands = np.array([schedule.command(t) for t in times])
    expected = np.zeros((12, 6))
    expected[2 * np.arange(6), np.arange(6)] = 1.5
    expected[2 * np.arange(6) + 1, np.arange(6)] = -1.5
    np.testing.assert_allclose(commands, expected)
    offsets = np.cumsum(commands * 0.1, axis=0)  # joint displacement after each period
    np.testing.assert_allclose(offsets[-1], 0.0, atol=1e-15)  # back at the start
    out_rows = np.rint(schedule.pose_sample_times() / 0.1).astype(int) - 1
    np.testing.assert_allclose(offsets[out_rows], 0.15 * np.eye(6), atol=1e-15)
    assert all(schedule.is_exploring(t) for t in times)
    assert not schedule.is_exploring(1.2) and not schedule.is_exploring(-0.1)
    np.testing.assert_array_equal(schedule.command(1.2), np.zeros(6))
    np.testing.assert_array_equal(schedule.command(0.05), schedule.command(0.0))


@pytest.mark.parametrize(
    "kwargs",
    [{"amplitude_rad": 0.0}, {"amplitude_rad": np.nan}, {"period": -0.1}, {"num_joints": 0}],
)
def test_exploration_schedule_rejects_bad_parameters(kwargs):
    with pytest.raises(DrakeIbvsError):
        ExplorationSchedule(**kwargs)


def test_gate_innovations_skips_only_the_outlying_point():
    rng = np.random.default_rng(0)
    J = rng.normal(scale=100.0, size=(20, 6))
    dq = rng.normal(scale=0.02, size=6)
    ds = J @ dq + rng.uniform(-2, 2, size=20)
    gated, count = gate_innovations(J, ds, dq, gate=4.0, floor_px=10.0)
    assert count == 0 and gated is ds
    ds_bad = ds.copy()
    ds_bad[8:10] += (30.0, 0.0)
    ds_bad[0:2] = np.nan  # an unseen point is neither counted nor changed
    gated, count = gate_innovations(J, ds_bad, dq, gate=4.0, floor_px=10.0)
    assert count == 1
    assert np.all(np.isnan(gated[8:10])) and np.all(np.isnan(gated[0:2]))
    np.testing.assert_array_equal(gated[2:8], ds_bad[2:8])
    np.testing.assert_array_equal(gated[10:], ds_bad[10:])
    # Below the floor nothing is an outlier, however small the others' innovations.
    exact = J @ dq
    exact[4:6] += (6.0, 0.0)
    assert gate_innovations(J, exact, dq, gate=4.0, floor_px=10.0)[1] == 0
    assert gate_innovations(J, exact, dq, gate=4.0, floor_px=1.0)[1] == 1
