"""Tests of the BroydenJacobianEstimator LeafSystem, alone, with fixed input values."""

import numpy as np
import pytest

from drake_ibvs.control import ExplorationSchedule
from drake_ibvs.control.exploration import REEXPLORING_TO_REFIT, REEXPLORING_TO_RESTART
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.broyden_jacobian_estimator import BroydenJacobianEstimator

M, N = 5, 6
PERIOD = 0.1
Q_START = np.array([-0.377, 0.9424, -0.8168, 0.1026, 1.9478, 0.6284])


def true_jacobian(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=200.0, size=(4 * M, N))


class LinearPlantDriver:
    """Feeds the estimator s = J_true q + s0 and q, one periodic update at a time."""

    def __init__(self, estimator: BroydenJacobianEstimator, J_true: np.ndarray):
        self.estimator = estimator
        self.J_true = J_true
        self.s0 = np.random.default_rng(99).uniform(50.0, 250.0, size=4 * M)
        self.context = estimator.CreateDefaultContext()

    def sample(self, q: np.ndarray, s: np.ndarray | None = None) -> None:
        if s is None:
            s = self.J_true @ q + self.s0
        est, ctx = self.estimator, self.context
        est.GetInputPort("features").FixValue(ctx, s)
        est.GetInputPort("q").FixValue(ctx, q)
        ctx.SetDiscreteState(est.EvalUniquePeriodicDiscreteUpdate(ctx))
        ctx.SetTime(ctx.get_time() + est.period)

    def explore(self, q0: np.ndarray, schedule: ExplorationSchedule) -> np.ndarray:
        q = q0.copy()
        self.sample(q)
        for k in range(2 * schedule.num_joints):
            q = q + schedule.command(k * schedule.period) * schedule.period
            self.sample(q)
        return q

    def jacobian_output(self) -> np.ndarray:
        out = self.estimator.GetOutputPort("jacobian").Eval(self.context)
        return np.asarray(out).reshape(4 * M, N)


def test_ports():
    est = BroydenJacobianEstimator(M)
    assert est.GetInputPort("features").size() == 4 * M
    assert est.GetInputPort("q").size() == N
    assert est.GetOutputPort("jacobian").size() == 4 * M * N
    assert est.method == "rls"
    np.testing.assert_array_equal(
        est.GetOutputPort("jacobian").Eval(est.CreateDefaultContext()), np.zeros(4 * M * N)
    )


@pytest.mark.parametrize(
    "kwargs",
    [{"method": "broyden"}, {"method": "rls", "initial_covariance": 1e13}],
)
def test_exploration_recovers_linear_map(kwargs):
    J_true = true_jacobian()
    driver = LinearPlantDriver(BroydenJacobianEstimator(M, period=PERIOD, **kwargs), J_true)
    q0 = Q_START
    q_end = driver.explore(q0, ExplorationSchedule(amplitude_rad=0.1, period=PERIOD))
    np.testing.assert_allclose(q_end, q0, atol=1e-12)
    scale = np.abs(J_true).max()
    np.testing.assert_allclose(driver.jacobian_output(), J_true, rtol=0, atol=1e-9 * scale)


def test_partial_broyden_steps_leave_the_explored_jacobian_short():
    """alpha < 1 from J = 0: out and back leave each column at (1 - (1 - alpha)^2) of it."""
    J_true = true_jacobian(5)
    est = BroydenJacobianEstimator(M, method="broyden", broyden_step=0.3, period=PERIOD)
    driver = LinearPlantDriver(est, J_true)
    driver.explore(Q_START, ExplorationSchedule(amplitude_rad=0.1, period=PERIOD))
    np.testing.assert_allclose(driver.jacobian_output(), 0.51 * J_true, rtol=1e-9)


@pytest.mark.parametrize("method", ["broyden", "rls"])
def test_initial_fit_recovers_the_map_then_hands_over_to_the_method(method):
    J_true = true_jacobian(6)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    est = BroydenJacobianEstimator(
        M,
        method=method,
        broyden_step=0.3,
        forgetting=0.5,
        initial_covariance=1e13,
        initial_fit_steps=schedule.num_moves,
        period=PERIOD,
    )
    driver = LinearPlantDriver(est, J_true)
    q = driver.explore(Q_START, schedule)
    scale = np.abs(J_true).max()
    np.testing.assert_allclose(driver.jacobian_output(), J_true, rtol=0, atol=1e-9 * scale)
    # After the fit the method's own update runs: a new secant along joint 1 on a changed map.
    driver.J_true = J_true.copy()
    driver.J_true[:, 0] += 100.0
    driver.s0 = driver.s0 - 100.0 * q[0]  # the same image at q: only the slope has changed
    dq = np.zeros(N)
    dq[0] = 0.1
    driver.sample(q + dq)
    column = driver.jacobian_output()[:, 0]
    if method == "broyden":  # 30 % of the way to the new secant
        np.testing.assert_allclose(column, J_true[:, 0] + 0.3 * 100.0, rtol=1e-9)
    else:  # RLS from the fit's P = I / (2 a^2) = 50: a P dq^T dq / (rho + ...) = 1/2 step
        np.testing.assert_allclose(column, J_true[:, 0] + 0.5 * 100.0, rtol=1e-6)


def test_initial_fit_counts_only_updates_that_saw_the_features():
    """Increments with no feature seen are not among the fit's K updates."""
    J_true = true_jacobian(9)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    est = BroydenJacobianEstimator(
        M,
        method="broyden",
        broyden_step=0.3,
        initial_covariance=1e13,
        initial_fit_steps=schedule.num_moves,
    )
    driver = LinearPlantDriver(est, J_true)
    q = Q_START.copy()
    driver.sample(q)
    for k in range(2 * N):
        q = q + schedule.command(k * PERIOD) * PERIOD
        s = J_true @ q + driver.s0
        driver.sample(q, np.full(4 * M, np.nan) if k == 0 else s)  # joint 1 out: not seen
    # The unseen image spoils both joint-1 increments (out, and back from it): 10 updates.
    J = driver.jacobian_output()
    np.testing.assert_array_equal(J[:, 0], 0.0)
    np.testing.assert_allclose(J[:, 1:], J_true[:, 1:], rtol=0, atol=1e-9 * np.abs(J_true).max())
    # So the next update is still least squares: with P = p I on the unexcited joint 1 it is
    # the full secant, where a 0.3 Broyden step would go 30 % of the way.
    dq = np.zeros(N)
    dq[0] = 0.1
    driver.sample(q + dq)
    np.testing.assert_allclose(driver.jacobian_output()[:, 0], J_true[:, 0], rtol=1e-9)


def test_initial_fit_averages_noisy_out_and_back_moves():
    """Least squares over the 2N moves averages the out and back secants of each joint; a full
    Broyden step keeps only the last one. With frame noise n_k the two secants of a joint are
    J + (n1 - n0) / a and J + (n1 - n2) / a: their mean has 3/4 of the variance of one."""
    J_true = true_jacobian(7)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    rng = np.random.default_rng(0)
    squared = {0: 0.0, schedule.num_moves: 0.0}
    for _ in range(50):
        noise = rng.uniform(-3, 3, size=(2 * N + 1, 4 * M))
        for fit in squared:
            est = BroydenJacobianEstimator(M, method="broyden", initial_fit_steps=fit)
            driver = LinearPlantDriver(est, J_true)
            q = Q_START.copy()
            driver.sample(q, J_true @ q + driver.s0 + noise[0])
            for k in range(2 * N):
                q = q + schedule.command(k * PERIOD) * PERIOD
                driver.sample(q, J_true @ q + driver.s0 + noise[k + 1])
            squared[fit] += np.sum((driver.jacobian_output() - J_true) ** 2)
    ratio = np.sqrt(squared[schedule.num_moves] / squared[0])
    assert abs(ratio - np.sqrt(0.75)) < 0.05


@pytest.mark.parametrize("method", ["broyden", "rls"])
def test_one_period_feature_latency_needs_q_delay(method):
    """A state-output feature source shows at kT the image of (k-1)T (the initial one is NaN)."""
    J_true = true_jacobian(8)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    qs = Q_START + np.cumsum(
        [np.zeros(N)] + [schedule.command(k * PERIOD) * PERIOD for k in range(2 * N)], axis=0
    )
    results = {}
    for delay in (0, 1):
        est = BroydenJacobianEstimator(
            M, method=method, initial_covariance=1e13, q_delay_periods=delay
        )
        driver = LinearPlantDriver(est, J_true)
        s_latched = np.full(4 * M, np.nan)
        for q in list(qs) + [qs[-1]]:
            driver.sample(q, s_latched)
            s_latched = J_true @ q + driver.s0
        results[delay] = np.abs(driver.jacobian_output() - J_true).max() / np.abs(J_true).max()
    assert results[1] < 1e-9
    assert results[0] > 0.1  # mis-paired ds and dq: a wrong estimate


def test_rls_default_covariance_error_is_as_predicted():
    """With P0 = p I the first column update is short by rho / (rho + p a^2)."""
    J_true = true_jacobian(1)
    est = BroydenJacobianEstimator(M, method="rls", forgetting=0.95)
    driver = LinearPlantDriver(est, J_true)
    driver.sample(np.zeros(N))
    dq = np.zeros(N)
    dq[0] = 0.1
    driver.sample(dq)
    shortfall = 0.95 / (0.95 + 1e6 * 0.01)
    np.testing.assert_allclose(driver.jacobian_output()[:, 0], (1 - shortfall) * J_true[:, 0])
    np.testing.assert_array_equal(driver.jacobian_output()[:, 1:], 0.0)


@pytest.mark.parametrize("method", ["broyden", "rls"])
def test_invisible_point_rows_keep_their_value(method):
    J_true = true_jacobian(2)
    J_init = np.full((4 * M, N), 7.0)
    est = BroydenJacobianEstimator(
        M, method=method, initial_jacobian=J_init, initial_covariance=1e13
    )
    driver = LinearPlantDriver(est, J_true)
    hidden = [2, 3, 4 * M - 2, 4 * M - 1]  # left point 2, right point M
    # Mutually orthogonal steps: Broyden is then exact after N of them (like RLS, P0 large).
    steps = 0.05 * np.linalg.qr(np.random.default_rng(3).normal(size=(N, N)))[0].T
    q = np.zeros(N)
    driver.sample(q)
    for dq in steps:
        q = q + dq
        s = J_true @ q + driver.s0
        s[hidden] = np.nan
        driver.sample(q, s)
    J = driver.jacobian_output()
    np.testing.assert_array_equal(J[hidden], J_init[hidden])
    visible = np.setdiff1d(np.arange(4 * M), hidden)
    np.testing.assert_allclose(J[visible], J_true[visible], rtol=1e-6)


def test_small_steps_accumulate_into_one_secant():
    J_true = true_jacobian(4)
    est = BroydenJacobianEstimator(M, method="broyden", min_joint_step=1e-3)
    driver = LinearPlantDriver(est, J_true)
    q = np.zeros(N)
    driver.sample(q)
    q[1] = 6e-4
    driver.sample(q)  # |dq| < 1e-3: no update, previous sample kept
    np.testing.assert_array_equal(driver.jacobian_output(), 0.0)
    q[1] = 1.2e-3
    driver.sample(q)  # accumulated baseline 1.2e-3 from the first sample
    np.testing.assert_allclose(driver.jacobian_output()[:, 1], J_true[:, 1], rtol=1e-9)


def test_rls_with_forgetting_tracks_changing_map_better():
    J_start = true_jacobian(5)
    drift = np.random.default_rng(6).normal(scale=2.0, size=J_start.shape)
    errors = {}
    for rho in (1.0, 0.9):
        est = BroydenJacobianEstimator(M, method="rls", forgetting=rho)
        driver = LinearPlantDriver(est, J_start)
        rng = np.random.default_rng(7)
        q, s = np.zeros(N), driver.s0.copy()
        driver.sample(q, s)
        for k in range(100):
            dq = rng.normal(scale=0.02, size=N)
            q, s = q + dq, s + (J_start + k * drift) @ dq
            driver.sample(q, s)
        errors[rho] = np.linalg.norm(driver.jacobian_output() - (J_start + 99 * drift))
    assert errors[0.9] < 0.25 * errors[1.0]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"num_points": 0},
        {"method": "newton"},
        {"forgetting": 0.0},
        {"forgetting": 1.1},
        {"period": 0.0},
        {"initial_jacobian": np.zeros((3, 3))},
        {"initial_jacobian": np.full((4 * M, N), np.nan)},
        {"initial_covariance": -1.0},
        {"initial_covariance": 1e6, "max_covariance": 1e3},
        {"broyden_step": 2.0},
        {"initial_fit_steps": -1},
        {"initial_fit_steps": 1.5},
        {"min_joint_step": -1.0},
        {"q_delay_periods": 2},
    ],
)
def test_bad_parameters_raise(kwargs):
    args = {"num_points": M, **kwargs}
    with pytest.raises(DrakeIbvsError):
        BroydenJacobianEstimator(**args)


def _explored_before_the_map_changed(method: str, J_true: np.ndarray):
    """An estimator that explored J_true (``reexploring`` down), its driver, whose map has
    since changed to another (the same image at the arm's q), and that q."""
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    est = BroydenJacobianEstimator(
        M,
        method=method,
        broyden_step=0.3,
        initial_covariance=1e13,
        period=PERIOD,
        refit_steps=schedule.num_moves,
    )
    driver = LinearPlantDriver(est, J_true)
    est.GetInputPort("reexploring").FixValue(driver.context, [0.0])
    q = driver.explore(Q_START, schedule)
    before = driver.jacobian_output()
    if method == "broyden":  # partial steps: short of the map
        assert np.max(np.abs(before - J_true)) > 0.3 * np.abs(J_true).max()
    driver.J_true = true_jacobian(9)  # the map has changed since (another pose)
    driver.s0 = driver.s0 + (J_true - driver.J_true) @ q  # the same image at q
    return est, driver, q, schedule


@pytest.mark.parametrize("method", ["broyden", "rls"])
def test_rising_reexploring_flag_fits_the_new_moves_alone(method):
    """A re-exploration: the current sample starts the moves, and the next 2N updates are the
    least-squares fit of those moves, whatever J was (here: a map that has changed)."""
    est, driver, q, schedule = _explored_before_the_map_changed(method, true_jacobian(8))
    flag = est.GetInputPort("reexploring")
    flag.FixValue(driver.context, [REEXPLORING_TO_REFIT])
    q = driver.explore(q, schedule)  # the flag stays up while the moves run
    scale = np.abs(driver.J_true).max()
    np.testing.assert_allclose(driver.jacobian_output(), driver.J_true, atol=1e-9 * scale)
    np.testing.assert_allclose(est.covariance(driver.context), np.eye(N) / 0.02, rtol=1e-6)
    flag.FixValue(driver.context, [0.0])
    driver.sample(q)  # no new fit while the flag stays down
    np.testing.assert_allclose(driver.jacobian_output(), driver.J_true, atol=1e-9 * scale)


def test_a_restart_flag_learns_j_again_as_the_run_began():
    """``reexploring`` rising to REEXPLORING_TO_RESTART (a stall) throws J away and learns it
    again with the method's own partial steps, as the run began: 0.51 of the new map at
    alpha = 0.3, where the refit above recovers it whole."""
    est, driver, q, schedule = _explored_before_the_map_changed("broyden", true_jacobian(8))
    est.GetInputPort("reexploring").FixValue(driver.context, [REEXPLORING_TO_RESTART])
    driver.explore(q, schedule)
    scale = np.abs(driver.J_true).max()
    partial = (1.0 - 0.7**2) * driver.J_true
    np.testing.assert_allclose(driver.jacobian_output(), partial, atol=1e-9 * scale)


def test_a_reset_without_an_initial_fit_learns_with_secant_steps():
    J_true = true_jacobian(13)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    est = BroydenJacobianEstimator(
        M, method="broyden", broyden_step=0.3, period=PERIOD, refit_steps=schedule.num_moves
    )
    driver = LinearPlantDriver(est, J_true)
    reset = est.GetInputPort("reset")
    reset.FixValue(driver.context, [0.0])
    q = driver.explore(Q_START, schedule)
    reset.FixValue(driver.context, [1.0])
    driver.sample(q)
    np.testing.assert_array_equal(driver.jacobian_output(), 0.0)
    reset.FixValue(driver.context, [0.0])
    for k in range(schedule.num_moves):
        q = q + schedule.command(k * PERIOD) * PERIOD
        driver.sample(q)
    np.testing.assert_allclose(driver.jacobian_output(), (1.0 - 0.7**2) * J_true, rtol=1e-9)


def test_reexploring_is_ignored_without_refit_steps():
    J_true = true_jacobian(8)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    est = BroydenJacobianEstimator(M, method="broyden", broyden_step=0.3, period=PERIOD)
    driver = LinearPlantDriver(est, J_true)
    est.GetInputPort("reexploring").FixValue(driver.context, [1.0])
    driver.explore(Q_START, schedule)
    partial = 1.0 - 0.7**2  # the 0.51 of the partial Broyden steps, no fit
    np.testing.assert_allclose(driver.jacobian_output(), partial * J_true, rtol=1e-9)


def test_new_inputs_have_sizes_and_leave_the_estimate_alone_unconnected():
    est = BroydenJacobianEstimator(M)
    assert est.GetInputPort("fresh").size() == 1
    assert est.GetInputPort("reset").size() == 1
    J_true = true_jacobian(10)
    runs = []
    for connect in (False, True):
        est = BroydenJacobianEstimator(M, method="broyden", broyden_step=0.3, period=PERIOD)
        driver = LinearPlantDriver(est, J_true)
        if connect:
            est.GetInputPort("fresh").FixValue(driver.context, [1.0])
            est.GetInputPort("reset").FixValue(driver.context, [0.0])
        driver.explore(Q_START, ExplorationSchedule(amplitude_rad=0.1, period=PERIOD))
        runs.append(driver.jacobian_output())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_point_hidden_at_the_last_sample_does_not_update_its_rows():
    J_true = true_jacobian(11)
    J_init = np.full((4 * M, N), 3.0)
    est = BroydenJacobianEstimator(M, method="broyden", initial_jacobian=J_init)
    driver = LinearPlantDriver(est, J_true)
    q = np.zeros(N)
    s = J_true @ q + driver.s0
    s[0:2] = np.nan  # left point 0 hidden at the first sample only
    driver.sample(q, s)
    q = q + 0.05 * np.eye(N)[0]
    driver.sample(q)  # seen now, not at the previous sample
    J = driver.jacobian_output()
    np.testing.assert_array_equal(J[0:2], J_init[0:2])
    np.testing.assert_allclose(J[2:, 0], J_true[2:, 0], rtol=1e-9)


def test_stale_frames_make_no_update_and_keep_the_previous_sample():
    J_true = true_jacobian(12)
    est = BroydenJacobianEstimator(M, method="broyden")
    driver = LinearPlantDriver(est, J_true)
    fresh = est.GetInputPort("fresh")
    fresh.FixValue(driver.context, [1.0])
    q0 = np.zeros(N)
    driver.sample(q0)
    s_held = J_true @ q0 + driver.s0
    q = q0 + 0.05 * np.eye(N)[2]
    fresh.FixValue(driver.context, [0.0])
    driver.sample(q, s_held)  # the joints moved, the (held) image did not
    np.testing.assert_array_equal(driver.jacobian_output(), 0.0)
    fresh.FixValue(driver.context, [1.0])
    driver.sample(q)  # the first fresh frame measures dq from the last fresh sample
    np.testing.assert_allclose(driver.jacobian_output()[:, 2], J_true[:, 2], rtol=1e-9)
    # Without the flag the held frame would have been read as "no image motion":
    est2 = BroydenJacobianEstimator(M, method="broyden")
    driver2 = LinearPlantDriver(est2, J_true)
    driver2.sample(q0)
    driver2.sample(q, s_held)
    np.testing.assert_allclose(driver2.jacobian_output()[:, 2], 0.0, atol=1e-9)


@pytest.mark.parametrize("method", ["broyden", "rls"])
def test_reset_throws_the_estimate_away_and_starts_a_new_fit(method):
    """With an initial fit, a reset fits J to the next moves again, as the run began."""
    J_true = true_jacobian(13)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=PERIOD)
    est = BroydenJacobianEstimator(
        M,
        method=method,
        broyden_step=0.3,
        initial_covariance=1e13,
        period=PERIOD,
        initial_fit_steps=schedule.num_moves,
        refit_steps=schedule.num_moves,
    )
    driver = LinearPlantDriver(est, J_true)
    reset = est.GetInputPort("reset")
    reset.FixValue(driver.context, [0.0])
    q = driver.explore(Q_START, schedule)
    assert np.any(driver.jacobian_output() != 0.0)
    reset.FixValue(driver.context, [1.0])
    driver.sample(q)
    np.testing.assert_array_equal(driver.jacobian_output(), 0.0)  # back to initial_jacobian
    reset.FixValue(driver.context, [0.0])
    for k in range(schedule.num_moves):  # the moves of the re-exploration
        q = q + schedule.command(k * PERIOD) * PERIOD
        driver.sample(q)
    scale = np.abs(J_true).max()
    np.testing.assert_allclose(driver.jacobian_output(), J_true, atol=1e-9 * scale)


def test_innovation_gate_keeps_one_outlier_from_bending_the_estimate():
    J_true = true_jacobian(14)
    rng = np.random.default_rng(15)
    results = {}
    for gate in (0.0, 4.0):
        est = BroydenJacobianEstimator(
            M, method="rls", initial_jacobian=J_true, innovation_gate=gate, period=PERIOD
        )
        driver = LinearPlantDriver(est, J_true)
        q = np.zeros(N)
        driver.sample(q)
        for k in range(6):
            q = q + rng.normal(scale=0.03, size=N)
            s = J_true @ q + driver.s0 + rng.uniform(-1, 1, size=4 * M)
            if k == 2:
                s[6:8] += (40.0, -25.0)  # a reflection taken for left LED 3, for one frame
            driver.sample(q, s)
        results[gate] = (driver.jacobian_output(), est.rejected_points(driver.context))
    scale = np.abs(J_true).max()
    error_off = np.max(np.abs(results[0.0][0] - J_true)) / scale
    error_on = np.max(np.abs(results[4.0][0] - J_true)) / scale
    assert results[0.0][1] == 0
    assert results[4.0][1] == 2  # the jump there and the jump back
    assert error_on < 0.1 * error_off


def test_innovation_gate_lets_a_wrong_estimate_be_corrected():
    J_true = true_jacobian(16)
    est = BroydenJacobianEstimator(
        M, method="broyden", initial_jacobian=0.5 * J_true, innovation_gate=4.0
    )
    driver = LinearPlantDriver(est, J_true)
    q = np.zeros(N)
    driver.sample(q)
    q = q + 0.05 * np.eye(N)[1]
    driver.sample(q)  # every point's innovation is large: none is an outlier
    assert est.rejected_points(driver.context) == 0
    np.testing.assert_allclose(driver.jacobian_output()[:, 1], J_true[:, 1], rtol=1e-9)


@pytest.mark.parametrize("kwargs", [{"innovation_gate": -1.0}, {"innovation_floor_px": np.nan}])
def test_bad_gate_parameters_raise(kwargs):
    with pytest.raises(DrakeIbvsError, match="innovation"):
        BroydenJacobianEstimator(M, **kwargs)


def test_a_secant_within_the_pixel_noise_is_skipped_after_the_exploration():
    """Past ``exploration_end``, a joint step whose image change is under the bound makes no
    update and keeps the previous sample; a larger one updates as usual, and so does a small
    one during the exploratory moves."""
    J_true = np.random.default_rng(5).normal(scale=10.0, size=(4 * M, N))  # ~10 px/rad
    est = BroydenJacobianEstimator(M, method="broyden", min_image_step_px=2.5, exploration_end=0.15)
    driver = LinearPlantDriver(est, J_true)
    q = np.zeros(N)
    driver.sample(q)  # t = 0
    q = q + 0.1 * np.eye(N)[0]  # ~1 px RMS, but during the exploration: learnt
    driver.sample(q)  # t = 0.1
    learnt = driver.jacobian_output()
    np.testing.assert_allclose(learnt[:, 0], J_true[:, 0], rtol=1e-9)

    q_small = q + 0.1 * np.eye(N)[1]  # ~1 px RMS after the exploration: noise, skipped
    driver.sample(q_small)  # t = 0.2
    np.testing.assert_array_equal(driver.jacobian_output(), learnt)
    q_large = q_small + 0.4 * np.eye(N)[1]  # 0.5 rad from the kept sample: ~5 px, learnt
    driver.sample(q_large)
    np.testing.assert_allclose(driver.jacobian_output()[:, 1], J_true[:, 1], rtol=1e-9)


def test_a_secant_within_the_noise_still_counts_in_a_reexploration_fit():
    J_true = np.random.default_rng(6).normal(scale=10.0, size=(4 * M, N))
    est = BroydenJacobianEstimator(M, method="broyden", min_image_step_px=2.5, refit_steps=2)
    driver = LinearPlantDriver(est, J_true)
    est.GetInputPort("reexploring").FixValue(driver.context, [1.0])  # the fit starts here
    q = np.zeros(N)
    driver.sample(q)
    driver.sample(q + 0.1 * np.eye(N)[3])  # ~1 px RMS: learnt, as one of the fit's moves
    np.testing.assert_allclose(driver.jacobian_output()[:, 3], J_true[:, 3], rtol=1e-3)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"min_image_step_px": -1.0}, "min_image_step_px"), ({"exploration_end": np.inf}, "finite")],
)
def test_bad_image_step_parameters_raise(kwargs, message):
    with pytest.raises(DrakeIbvsError, match=message):
        BroydenJacobianEstimator(M, **kwargs)
