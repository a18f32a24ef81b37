"""Tests of the IbvsController LeafSystem: alone with fixed inputs, and in closed loop with a
linear "plant" s = J_true q (+ s0) integrated by a Drake Simulator."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    AffineSystem,
    ConstantVectorSource,
    Demultiplexer,
    Integrator,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_ibvs.control import ExplorationSchedule, Reexploration
from drake_ibvs.control.exploration import (
    REEXPLORING_TO_REFIT,
    REEXPLORING_TO_RESTART,
    inward_move_signs,
)
from drake_ibvs.control.ibvs_law import PUMA560_MAX_JOINT_VELOCITY
from drake_ibvs.diagram.servo_config import ControllerConfig
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.broyden_jacobian_estimator import BroydenJacobianEstimator
from drake_ibvs.systems.ibvs_controller import IbvsController

M, N = 5, 6
T = 0.1
Q0 = np.array([-0.377, 0.9424, -0.8168, 0.1026, 1.9478, 0.6284])


def true_jacobian(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=200.0, size=(4 * M, N))


S0 = np.random.default_rng(42).uniform(50.0, 250.0, size=4 * M)


def features(J_true: np.ndarray, q: np.ndarray) -> np.ndarray:
    return J_true @ q + S0


def one_update(controller: IbvsController, t: float = 5.0, **inputs) -> np.ndarray:
    ctx = controller.CreateDefaultContext()
    ctx.SetTime(t)
    for name, value in inputs.items():
        controller.GetInputPort(name).FixValue(ctx, value)
    ctx.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(ctx))
    return np.asarray(controller.GetOutputPort("joint_velocity_command").Eval(ctx))


def build_loop(controller, J_true, reference=None, estimator=None):
    """Integrator q' = command, s = J_true q + S0; constant or trajectory reference."""
    builder = DiagramBuilder()
    builder.AddSystem(controller)
    if estimator is not None:
        builder.AddSystem(estimator)
    integrator = builder.AddSystem(Integrator(N))
    plant = builder.AddSystem(
        AffineSystem(D=J_true, y0=S0)  # feedthrough only: s = J_true q + S0
    )
    builder.Connect(integrator.get_output_port(), plant.get_input_port())
    builder.Connect(plant.get_output_port(), controller.GetInputPort("features"))
    builder.Connect(controller.GetOutputPort("joint_velocity_command"), integrator.get_input_port())
    if isinstance(reference, PiecewisePolynomial):
        source = builder.AddSystem(TrajectorySource(reference, output_derivative_order=1))
        demux = builder.AddSystem(Demultiplexer([4 * M, 4 * M]))
        builder.Connect(source.get_output_port(), demux.get_input_port())
        builder.Connect(demux.get_output_port(0), controller.GetInputPort("reference"))
        builder.Connect(demux.get_output_port(1), controller.GetInputPort("reference_rate"))
    else:
        ref = builder.AddSystem(ConstantVectorSource(reference))
        rate = builder.AddSystem(ConstantVectorSource(np.zeros(4 * M)))
        builder.Connect(ref.get_output_port(), controller.GetInputPort("reference"))
        builder.Connect(rate.get_output_port(), controller.GetInputPort("reference_rate"))
    if estimator is None:
        J_source = builder.AddSystem(ConstantVectorSource(J_true.ravel()))
        builder.Connect(J_source.get_output_port(), controller.GetInputPort("jacobian"))
    else:
        builder.Connect(plant.get_output_port(), estimator.GetInputPort("features"))
        builder.Connect(integrator.get_output_port(), estimator.GetInputPort("q"))
        builder.Connect(estimator.GetOutputPort("jacobian"), controller.GetInputPort("jacobian"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    integrator.set_integral_value(
        integrator.GetMyMutableContextFromRoot(simulator.get_mutable_context()), Q0
    )
    return simulator, integrator


def joint_positions(simulator, integrator) -> np.ndarray:
    ctx = integrator.GetMyContextFromRoot(simulator.get_context())
    return integrator.get_output_port().Eval(ctx).copy()


def test_ports_and_defaults():
    c = IbvsController(M)
    for name in ("features", "reference", "reference_rate"):
        assert c.GetInputPort(name).size() == 4 * M
    assert c.GetInputPort("jacobian").size() == 4 * M * N
    assert c.GetOutputPort("joint_velocity_command").size() == N
    # The defaults are the scenarios' servo (ControllerConfig): 3.75 1/s falling to 2 at the
    # goal, no velocity limits, at least 3 points per image.
    config = ControllerConfig()
    assert c.gain.far == config.gain and c.gain.at_goal == config.gain_at_goal
    assert c.gain.far * c.period < 1
    assert c.max_joint_velocity is None and config.max_joint_velocity is None


#: What the unit tests were written for: a constant gain of 2 1/s, PUMA-like velocity limits,
#: no point guard (each test states what it changes).
PLAIN = {
    "gain": 2.0,
    "gain_at_goal": None,
    "max_joint_velocity": PUMA560_MAX_JOINT_VELOCITY,
    "min_points_per_camera": 0,
    "singular_threshold": 0.0,
}


def _plain(**kwargs) -> IbvsController:
    return IbvsController(M, **{**PLAIN, **kwargs})


def error_ratios(controller: IbvsController, periods: int) -> np.ndarray:
    """|q_{k+1} - q*| / |q_k - q*| over ``periods`` camera periods of the linear loop."""
    J_true = true_jacobian()
    q_star = Q0 + np.array([0.2, -0.1, 0.15, 0.3, -0.2, 0.1])
    simulator, integrator = build_loop(controller, J_true, features(J_true, q_star))
    errors = []
    for k in range(1, periods + 1):
        simulator.AdvanceTo(k * T)
        errors.append(np.linalg.norm(joint_positions(simulator, integrator) - q_star))
    return np.array(errors[1:]) / np.array(errors[:-1])


@pytest.mark.parametrize("gain", [2.0, 5.0])
def test_closed_loop_converges_at_the_rate_of_the_gain(gain):
    controller = _plain(gain=gain, max_joint_velocity=None, damping=0.0)
    np.testing.assert_allclose(error_ratios(controller, 15), 1.0 - gain * T, rtol=1e-6)


def test_scheduled_gain_is_high_far_from_the_goal_and_low_at_it():
    controller = _plain(
        gain=5.0,
        gain_at_goal=1.0,
        gain_error_scale_px=10.0,
        max_joint_velocity=None,
        damping=0.0,
    )
    ratios = error_ratios(controller, 39)
    # Far away (an RMS image error of tens of px) the error shrinks by about 1 - 5 T per
    # period, near the goal by 1 - 1 T.
    assert ratios[0] == pytest.approx(1.0 - 5.0 * T, abs=0.01)
    assert ratios[-1] == pytest.approx(1.0 - 1.0 * T, abs=0.005)
    assert np.all(np.diff(ratios) >= -1e-9)  # the gain falls as the error does


def test_exploration_then_servo_with_estimated_jacobian():
    J_true = true_jacobian(1)
    q_star = Q0 + np.array([0.1, 0.2, -0.1, -0.2, 0.1, 0.3])
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=T)
    controller = _plain(exploration=schedule)
    estimator = BroydenJacobianEstimator(M, method="rls", initial_covariance=1e8)
    simulator, integrator = build_loop(
        controller, J_true, features(J_true, q_star), estimator=estimator
    )
    trace = []
    for k in range(1, 13):
        simulator.AdvanceTo(k * T)
        trace.append(joint_positions(simulator, integrator))
    offsets = np.array(trace) - Q0
    np.testing.assert_allclose(offsets[2 * np.arange(N)], 0.1 * np.eye(N), atol=1e-12)  # out
    np.testing.assert_allclose(offsets[-1], 0.0, atol=1e-12)  # back at the start
    J_est = estimator.jacobian(estimator.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(J_est, J_true, rtol=0, atol=1e-4 * np.abs(J_true).max())
    simulator.AdvanceTo(schedule.duration + 4.0)
    q = joint_positions(simulator, integrator)
    np.testing.assert_allclose(q, q_star, atol=1e-4)


@pytest.mark.parametrize("feedforward", [True, False])
def test_ramp_tracking_with_and_without_feedforward(feedforward):
    J_true = true_jacobian(2)
    q_rate = np.array([0.05, -0.02, 0.03, 0.04, -0.05, 0.02])  # rad/s
    s_start = features(J_true, Q0)
    s_end = features(J_true, Q0 + 10.0 * q_rate)
    reference = PiecewisePolynomial.FirstOrderHold([0.0, 10.0], np.column_stack([s_start, s_end]))
    gain = 2.0
    controller = _plain(gain=gain, feedforward=feedforward, damping=0.0)
    simulator, integrator = build_loop(controller, J_true, reference)
    simulator.AdvanceTo(8.0)
    lag = Q0 + 8.0 * q_rate - joint_positions(simulator, integrator)
    if feedforward:
        np.testing.assert_allclose(lag, 0.0, atol=1e-9)
    else:  # sampled steady state of e_{k+1} = (1 - lambda T) e_k + rate T: e = rate / lambda
        np.testing.assert_allclose(lag, q_rate / gain, rtol=1e-6)


def test_nan_reference_gives_zero_command():
    J_true = true_jacobian(3)
    c = _plain()
    s = features(J_true, Q0)
    ref = s + 10.0
    ref[5] = np.nan
    cmd = one_update(
        c, features=s, reference=ref, reference_rate=np.zeros(4 * M), jacobian=J_true.ravel()
    )
    np.testing.assert_array_equal(cmd, np.zeros(N))


def test_invisible_features_are_ignored_and_limits_keep_direction():
    J_true = true_jacobian(4)
    dq = np.array([0.5, -0.2, 0.1, 3.0, -0.1, 0.2])
    s_star = features(J_true, Q0)
    s = features(J_true, Q0 + dq)
    s[[0, 1, 10, 11]] = np.nan
    inputs = dict(
        features=s, reference=s_star, reference_rate=np.zeros(4 * M), jacobian=J_true.ravel()
    )
    free = one_update(_plain(max_joint_velocity=None, damping=0.0), **inputs)
    np.testing.assert_allclose(free, -2.0 * dq, rtol=1e-10)
    limited = one_update(_plain(damping=0.0), **inputs)
    limits = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    assert np.isclose(np.abs(limited / limits).max(), 1.0)
    np.testing.assert_allclose(limited / np.linalg.norm(limited), free / np.linalg.norm(free))


def test_exploration_command_is_output_without_reading_inputs():
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=T)
    c = _plain(exploration=schedule)
    for k in range(12):
        t = k * T
        np.testing.assert_array_equal(one_update(c, t=t), schedule.command(t))  # no inputs fixed


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gain": 0.0},
        {"gain": 10.0},  # gain * period = 1
        {"gain_at_goal": 0.0},
        {"gain_at_goal": 12.0},
        {"gain_at_goal": 1.0, "gain_error_scale_px": 0.0},
        {"period": -0.1},
        {"damping": -1.0},
        {"max_joint_velocity": 0.0},
        {"exploration": ExplorationSchedule(period=0.15)},  # not a multiple of 0.1 s
        {"exploration": ExplorationSchedule(num_joints=5)},
        {"exploration": ExplorationSchedule(amplitude_rad=0.2)},  # 2 rad/s > 1 rad/s
    ],
)
def test_bad_parameters_raise(kwargs):
    with pytest.raises(DrakeIbvsError):
        _plain(**kwargs)


def test_tracking_loss_runs_the_exploration_again_with_its_flag():
    """A tracking error above the threshold restarts the out-and-back moves from where the arm
    is, raises ``reexploring`` while they run, and at most ``max_count`` times, apart."""
    schedule = ExplorationSchedule(0.1, T, N)
    policy = Reexploration(tracking_error_px=25.0, max_count=2, min_interval_s=1.0)
    controller = _plain(max_joint_velocity=None, exploration=schedule, reexploration=policy)
    J = true_jacobian(3)
    s_star = S0.copy()
    ctx = controller.CreateDefaultContext()
    controller.GetInputPort("jacobian").FixValue(ctx, J.ravel())
    controller.GetInputPort("reference").FixValue(ctx, s_star)
    controller.GetInputPort("reference_rate").FixValue(ctx, np.zeros(4 * M))
    features_port = controller.GetInputPort("features")

    def step(t: float, error_px: float) -> tuple[np.ndarray, float]:
        ctx.SetTime(t)
        features_port.FixValue(ctx, s_star + error_px)  # RMS error = error_px
        ctx.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(ctx))
        command = controller.GetOutputPort("joint_velocity_command").Eval(ctx)
        return np.asarray(command), controller.GetOutputPort("reexploring").Eval(ctx)[0]

    t = schedule.duration + T
    command, flag = step(t, 24.0)  # below the threshold: the law
    assert flag == 0.0 and controller.reexploration_count(ctx) == 0
    np.testing.assert_allclose(
        command,
        one_update(
            _plain(max_joint_velocity=None, exploration=schedule),
            t,
            features=s_star + 24.0,
            reference=s_star,
            reference_rate=np.zeros(4 * M),
            jacobian=J.ravel(),
        ),
        rtol=1e-12,
    )
    start = t + T
    for k in range(schedule.num_moves):  # above it: the schedule's moves, whatever the error
        command, flag = step(start + k * T, 26.0 if k == 0 else 0.0)
        np.testing.assert_array_equal(command, schedule.command(k * T))
        assert flag == REEXPLORING_TO_REFIT
    assert controller.reexploration_count(ctx) == 1
    end = start + schedule.duration
    _, flag = step(end, 26.0)  # within min_interval_s of the last one: servo
    assert flag == 0.0 and controller.reexploration_count(ctx) == 1
    command, flag = step(end + policy.min_interval_s, 26.0)  # the second and last
    np.testing.assert_array_equal(command, schedule.command(0.0))
    assert flag == 1.0 and controller.reexploration_count(ctx) == 2
    later = end + policy.min_interval_s + schedule.duration + policy.min_interval_s
    _, flag = step(later, 26.0)
    assert flag == 0.0 and controller.reexploration_count(ctx) == 2
    assert controller.stall_reexploration_count(ctx) == 0  # lost tracks, not stalls


def _stall_controller(jacobian=None, image_sizes=None, **policy):
    schedule = ExplorationSchedule(0.1, T, N)
    policy = Reexploration(**{"tracking_error_px": 25.0, "stall_error_px": 3.0, **policy})
    controller = _plain(
        max_joint_velocity=None,
        exploration=schedule,
        reexploration=policy,
        image_sizes=image_sizes,
    )
    ctx = controller.CreateDefaultContext()
    J = true_jacobian(3) if jacobian is None else jacobian
    controller.GetInputPort("jacobian").FixValue(ctx, J.ravel())
    controller.GetInputPort("reference_rate").FixValue(ctx, np.zeros(4 * M))
    return controller, ctx, schedule


def _stall_step(controller, ctx, t: float, s_star: np.ndarray, error_px: float) -> float:
    ctx.SetTime(t)
    controller.GetInputPort("reference").FixValue(ctx, s_star)
    controller.GetInputPort("features").FixValue(ctx, s_star + error_px)  # RMS = error_px
    ctx.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(ctx))
    return controller.GetOutputPort("reexploring").Eval(ctx)[0]


def test_a_stall_at_a_standing_reference_runs_the_exploration_again():
    """s* at rest and the arm short of it by 4 px RMS, under the tracking threshold: after
    stall_time_s of samples the moves run again; at 2 px (within the bound) they do not."""
    for error_px, expected in ((4.0, True), (2.0, False)):
        controller, ctx, schedule = _stall_controller(stall_time_s=1.0)
        t0 = schedule.duration + T
        flags = [_stall_step(controller, ctx, t0 + k * T, S0, error_px) for k in range(15)]
        # 10 samples fill the 1 s window; the 11th update starts the moves.
        assert (controller.reexploration_count(ctx) == 1) is expected
        assert controller.stall_reexploration_count(ctx) == controller.reexploration_count(ctx)
        if expected:
            # ... flagged so that the estimator learns J again as the run began.
            assert flags[:10] == [0.0] * 10 and flags[10:] == [REEXPLORING_TO_RESTART] * 5


def test_a_moving_reference_a_short_window_or_a_falling_error_is_no_stall():
    controller, ctx, schedule = _stall_controller(stall_time_s=1.0)
    t0 = schedule.duration + T
    for k in range(30):  # s* moves a little each period: tracking, not a stall
        _stall_step(controller, ctx, t0 + k * T, S0 + 0.01 * k, 6.0)
    assert controller.reexploration_count(ctx) == 0
    t1 = t0 + 30 * T
    for k in range(11):  # at rest, the error falling from 8 to 4 px: progress, not a stall
        _stall_step(controller, ctx, t1 + k * T, S0, 8.0 - 0.4 * k)
    assert controller.reexploration_count(ctx) == 0
    t2 = t1 + 11 * T
    _stall_step(controller, ctx, t2, S0 + 1.0, 6.0)  # s* moves: the window starts again
    _stall_step(controller, ctx, t2 + T, S0 + 1.0, 0.0)
    for k in range(2, 10):  # at rest, but for less than the window
        _stall_step(controller, ctx, t2 + k * T, S0 + 1.0, 6.0)
    assert controller.reexploration_count(ctx) == 0
    # The mean decides, not each sample: nine samples at 6 px and one at 0 average 5.4 px.
    _stall_step(controller, ctx, t2 + 10 * T, S0 + 1.0, 6.0)
    assert controller.reexploration_count(ctx) == 1


def test_inward_move_signs_turn_each_move_away_from_the_nearest_border():
    """Point 0 sits 10 px from the right border of the left image; joint 0 moves u of every
    point by +100 px/rad, joint 1 by -100 px/rad: at a = 0.1 rad (x2 safety, 20 px) joint 0's
    out move must go -, and joint 1's +, so that point 0 moves left, inwards."""
    upper = np.repeat([[300.0, 300.0], [300.0, 300.0]], M, axis=0).ravel()
    s = np.full(4 * M, 150.0)
    s[0] = 290.0
    J = np.zeros((4 * M, N))
    J[0::2, 0], J[0::2, 1] = 100.0, -100.0
    signs, room = inward_move_signs(s, J, 0.1, upper)
    np.testing.assert_array_equal(signs[:2], [-1.0, 1.0])
    np.testing.assert_allclose(room[:2], [30.0, 30.0])  # 10 px + 20 px inwards
    np.testing.assert_array_equal(signs[2:], 1.0)  # joints that move nothing: as scheduled
    np.testing.assert_allclose(room[2:], 10.0)
    s[0] = np.nan  # unseen points do not count
    _, room = inward_move_signs(s, J, 0.1, upper)
    np.testing.assert_allclose(room[:2], 130.0)
    # A move too large either way: the room says so (negative).
    _, room = inward_move_signs(np.full(4 * M, 150.0), 10.0 * J, 0.1, upper)
    assert room[0] < 0.0


def _stall_with_image_sizes(s_star: np.ndarray, J: np.ndarray):
    controller, ctx, schedule = _stall_controller(
        J, image_sizes=((300, 300), (300, 300)), stall_time_s=0.5
    )
    t0 = schedule.duration + T
    for k in range(6):
        _stall_step(controller, ctx, t0 + k * T, s_star, 4.0)
    command = controller.GetOutputPort("joint_velocity_command").Eval(ctx)
    return controller, ctx, np.asarray(command), schedule


def test_a_stall_moves_the_joints_inwards_or_does_not_start():
    s_star = np.full(4 * M, 150.0)
    s_star[0] = 282.0  # + 4 px of error: 14 px from the right border
    J = np.zeros((4 * M, N))
    J[0::2, 0] = 50.0  # joint 0: +50 px/rad on every u, 10 px predicted at a = 0.1 rad
    controller, ctx, command, schedule = _stall_with_image_sizes(s_star, J)
    assert controller.reexploration_count(ctx) == 1
    np.testing.assert_array_equal(command, -schedule.command(0.0))  # joint 0 out the - way
    J[0::2, 1] = 1000.0  # joint 1 would move the points 200 px: out of view either way
    J[1::2, 1] = 1000.0
    controller, ctx, command, _ = _stall_with_image_sizes(s_star, J)
    assert controller.reexploration_count(ctx) == 0
    np.testing.assert_array_equal(controller.GetOutputPort("reexploring").Eval(ctx), [0.0])


def test_bad_image_sizes_raise():
    with pytest.raises(DrakeIbvsError, match="image_sizes"):
        _plain(image_sizes=((300, 300),))
    with pytest.raises(DrakeIbvsError, match="image_sizes"):
        _plain(image_sizes=((300, 0), (300, 300)))


def test_the_stall_test_alone_needs_no_tracking_threshold():
    controller, ctx, schedule = _stall_controller(tracking_error_px=None, stall_time_s=0.5)
    t0 = schedule.duration + T
    assert _stall_step(controller, ctx, t0, S0, 40.0) == 0.0  # no tracking test
    for k in range(1, 6):
        _stall_step(controller, ctx, t0 + k * T, S0, 40.0)
    assert controller.reexploration_count(ctx) == 1


@pytest.mark.parametrize(
    "kwargs",
    [
        {"tracking_error_px": 0.0},
        {"max_count": 0},
        {"min_interval_s": -1.0},
        {"stall_error_px": -1.0},
        {"stall_time_s": 0.0},
    ],
)
def test_bad_reexploration_raises(kwargs):
    with pytest.raises(DrakeIbvsError, match="Reexploration"):
        Reexploration(**kwargs)
    with pytest.raises(DrakeIbvsError, match="exploration schedule"):
        _plain(reexploration=Reexploration())


def servo_inputs(J_true: np.ndarray, q: np.ndarray, q_star: np.ndarray) -> dict:
    return {
        "features": features(J_true, q),
        "reference": features(J_true, q_star),
        "reference_rate": np.zeros(4 * M),
        "jacobian": J_true.ravel(),
    }


def run_updates(controller, context, times, **inputs):
    """Fix ``inputs`` (values or callables of k) and make one update at each time."""
    outputs = []
    for k, t in enumerate(times):
        context.SetTime(t)
        for name, value in inputs.items():
            controller.GetInputPort(name).FixValue(context, value(k) if callable(value) else value)
        context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
        outputs.append(
            {
                name: np.asarray(controller.GetOutputPort(name).Eval(context)).copy()
                for name in (
                    "joint_velocity_command",
                    "waiting",
                    "hold_reference",
                    "reexploring",
                    "singular",
                    "joint_limit",
                )
            }
        )
    return outputs


def test_new_ports_and_their_default_values():
    c = _plain()
    assert c.GetInputPort("fresh").size() == 1
    assert c.GetInputPort("reset").size() == 1
    assert c.GetInputPort("joint_positions").size() == N
    ctx = c.CreateDefaultContext()
    for name in ("hold_reference", "waiting", "singular", "joint_limit"):
        assert c.GetOutputPort(name).size() == 1
        assert c.GetOutputPort(name).Eval(ctx)[0] == 0.0
    assert np.all(c.GetOutputPort("limited_joints").Eval(ctx) == 0.0)
    # With the guards off and the new inputs unconnected, the command is the plain law's.
    J_true = true_jacobian(3)
    inputs = servo_inputs(J_true, Q0, Q0 + 0.05)
    plain = one_update(_plain(), **inputs)
    fresh = one_update(_plain(), fresh=[1.0], reset=[0.0], **inputs)
    np.testing.assert_array_equal(plain, fresh)
    assert np.any(plain != 0.0)


def test_too_few_points_in_one_image_stops_the_arm_and_holds_the_reference():
    J_true = true_jacobian(4)
    inputs = servo_inputs(J_true, Q0, Q0 + 0.05)
    s = inputs["features"].copy()
    s[0:6] = np.nan  # left points 0, 1, 2 unseen: 2 of 5 left
    inputs["features"] = s
    assert np.any(one_update(_plain(), **inputs) != 0.0)  # no guard: goes on
    c = _plain(min_points_per_camera=3)
    ctx = c.CreateDefaultContext()
    (out,) = run_updates(c, ctx, [5.0], **inputs)
    np.testing.assert_array_equal(out["joint_velocity_command"], 0.0)
    assert out["waiting"][0] == 1 and c.waiting(ctx) == 1
    assert out["hold_reference"][0] == 1.0
    s[0:2] = inputs["reference"][0:2]  # a third left point comes back
    (out,) = run_updates(c, ctx, [5.1], **{**inputs, "features": s})
    assert out["waiting"][0] == 0 and out["hold_reference"][0] == 0.0
    assert np.any(out["joint_velocity_command"] != 0.0)


def test_stale_frames_hold_the_last_command_then_stop_the_arm():
    J_true = true_jacobian(5)
    inputs = servo_inputs(J_true, Q0, Q0 + 0.05)
    c = _plain(max_stale_periods=2)
    ctx = c.CreateDefaultContext()
    fresh = [1.0, 0.0, 0.0, 0.0, 1.0]
    outs = run_updates(c, ctx, 5.0 + T * np.arange(5), fresh=lambda k: [fresh[k]], **inputs)
    first = outs[0]["joint_velocity_command"]
    assert np.any(first != 0.0)
    for k in (1, 2):  # held
        np.testing.assert_array_equal(outs[k]["joint_velocity_command"], first)
        assert outs[k]["waiting"][0] == 0
    np.testing.assert_array_equal(outs[3]["joint_velocity_command"], 0.0)
    assert outs[3]["waiting"][0] == 2 and outs[3]["hold_reference"][0] == 1.0
    assert outs[4]["waiting"][0] == 0
    np.testing.assert_array_equal(outs[4]["joint_velocity_command"], first)  # same inputs


def test_reset_starts_a_reexploration_without_a_policy():
    J_true = true_jacobian(6)
    schedule = ExplorationSchedule(amplitude_rad=0.1, period=T)
    c = _plain(exploration=schedule)
    ctx = c.CreateDefaultContext()
    times = 5.0 + T * np.arange(3)
    reset = [0.0, 1.0, 0.0]
    outs = run_updates(
        c, ctx, times, reset=lambda k: [reset[k]], **servo_inputs(J_true, Q0, Q0 + 0.05)
    )
    assert outs[0]["reexploring"][0] == 0.0
    for k in (1, 2):
        assert outs[k]["reexploring"][0] == REEXPLORING_TO_RESTART
        assert outs[k]["hold_reference"][0] == 1.0
        np.testing.assert_array_equal(
            outs[k]["joint_velocity_command"], schedule.command((k - 1) * T)
        )
    assert c.reexploration_count(ctx) == 0  # not counted against a policy's max_count
    # During the start-up exploration a reset changes nothing.
    c2 = _plain(exploration=schedule)
    ctx2 = c2.CreateDefaultContext()
    (out,) = run_updates(c2, ctx2, [0.3], reset=[1.0], **servo_inputs(J_true, Q0, Q0))
    np.testing.assert_array_equal(out["joint_velocity_command"], schedule.command(0.3))


def test_near_a_singularity_the_command_stays_bounded_and_is_reported():
    J_true = true_jacobian(7)
    U, sigma, Vt = np.linalg.svd(J_true, full_matrices=False)
    sigma[-1] = 1e-3  # px/rad: a singular direction
    J_singular = (U * sigma) @ Vt
    inputs = servo_inputs(J_true, Q0, Q0)
    inputs["jacobian"] = J_singular.ravel()
    error = 10.0 * U[:, -1]  # an image error along the singular direction, 10 px
    inputs["reference"] = inputs["features"] - error
    damping = 1.0
    c = _plain(max_joint_velocity=None, damping=damping, singular_threshold=5.0)
    ctx = c.CreateDefaultContext()
    (out,) = run_updates(c, ctx, [5.0], **inputs)
    assert out["singular"][0] == 1.0
    assert c.min_singular_value(ctx) == pytest.approx(1e-3, rel=1e-6)
    # |J^+ b| <= |b| / (2 mu) for the damped pseudo-inverse, b = lambda (s* - s).
    bound = c.gain * np.linalg.norm(error) / (2.0 * damping)
    assert np.linalg.norm(out["joint_velocity_command"]) <= bound * (1 + 1e-9)
    (out,) = run_updates(c, ctx, [5.1], **{**inputs, "jacobian": J_true.ravel()})
    assert out["singular"][0] == 0.0 and c.min_singular_value(ctx) > 5.0


def test_joint_limits_keep_q_inside_and_the_other_joints_take_over():
    J_true = true_jacobian(8)
    q_star = Q0 + np.array([0.3, -0.2, 0.25, 0.3, -0.2, 0.2])
    limits = np.column_stack([Q0 - 3.0, Q0 + 3.0])
    limits[0, 1] = Q0[0] + 0.15  # joint 1 may move 0.15 rad up, the goal wants 0.3
    margin = 0.02
    c = _plain(max_joint_velocity=None, damping=0.0, joint_limits=limits, joint_limit_margin=margin)
    unconnected, _ = build_loop(c, J_true, features(J_true, q_star))
    # build_loop leaves joint_positions unconnected: evaluating it must say so.
    with pytest.raises(DrakeIbvsError, match="joint_positions"):
        unconnected.AdvanceTo(T)

    builder = DiagramBuilder()
    controller = builder.AddSystem(
        IbvsController(
            M, max_joint_velocity=None, damping=0.0, joint_limits=limits, joint_limit_margin=margin
        )
    )
    integrator = builder.AddSystem(Integrator(N))
    plant = builder.AddSystem(AffineSystem(D=J_true, y0=S0))
    builder.Connect(integrator.get_output_port(), plant.get_input_port())
    builder.Connect(integrator.get_output_port(), controller.GetInputPort("joint_positions"))
    builder.Connect(plant.get_output_port(), controller.GetInputPort("features"))
    builder.Connect(controller.GetOutputPort("joint_velocity_command"), integrator.get_input_port())
    ref = builder.AddSystem(ConstantVectorSource(features(J_true, q_star)))
    rate = builder.AddSystem(ConstantVectorSource(np.zeros(4 * M)))
    J_source = builder.AddSystem(ConstantVectorSource(J_true.ravel()))
    builder.Connect(ref.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(rate.get_output_port(), controller.GetInputPort("reference_rate"))
    builder.Connect(J_source.get_output_port(), controller.GetInputPort("jacobian"))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    integrator.set_integral_value(integrator.GetMyMutableContextFromRoot(root), Q0)
    highest = -np.inf
    for k in range(1, 60):
        simulator.AdvanceTo(k * T)
        q = joint_positions(simulator, integrator)
        highest = max(highest, q[0])
    assert highest <= limits[0, 1] - margin + 1e-9
    assert q[0] == pytest.approx(limits[0, 1] - margin, abs=1e-6)  # resting on its margin
    ctx = controller.GetMyContextFromRoot(simulator.get_context())
    assert controller.GetOutputPort("joint_limit").Eval(ctx)[0] == 1.0
    held = controller.GetOutputPort("limited_joints").Eval(ctx)
    np.testing.assert_array_equal(held, np.eye(N)[0])  # joint 1 alone
    # The other joints take over: the image error is the least-squares one of the free joints
    # (joint 1 held), far below that of stopping every joint when joint 1 reaches its margin
    # (a uniform scaling; with the exact J the joints move on the straight line to q*).
    s_err = features(J_true, q) - features(J_true, q_star)
    fraction = (0.15 - margin) / 0.3
    stopped = features(J_true, Q0 + (q_star - Q0) * fraction) - features(J_true, q_star)
    free = np.arange(1, N)
    target = features(J_true, q_star) - S0 - J_true[:, 0] * q[0]
    best = np.linalg.lstsq(J_true[:, free], target, rcond=None)[0]
    np.testing.assert_allclose(q[free], best, atol=1e-4)
    assert np.linalg.norm(s_err) < 0.5 * np.linalg.norm(stopped)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"min_points_per_camera": 6},
        {"min_points_per_camera": -1},
        {"max_stale_periods": -1},
        {"joint_limits": np.zeros((6, 2))},
        {"joint_limits": np.zeros((5, 2))},
        {"joint_limit_margin": -0.1, "joint_limits": [[-1, 1]] * 6},
        {"singular_threshold": -1.0},
    ],
)
def test_bad_fault_guard_parameters_raise(kwargs):
    with pytest.raises(DrakeIbvsError):
        _plain(**kwargs)


def test_a_held_command_is_clipped_again_at_the_joint_limits():
    J_true = true_jacobian(9)
    inputs = servo_inputs(J_true, Q0, Q0 + 0.2)
    limits = np.column_stack([Q0 - 3.0, Q0 + 3.0])
    c = _plain(max_joint_velocity=None, joint_limits=limits, joint_limit_margin=0.0)
    ctx = c.CreateDefaultContext()
    (first,) = run_updates(c, ctx, [5.0], fresh=[1.0], joint_positions=Q0, **inputs)
    command = first["joint_velocity_command"]
    assert first["joint_limit"][0] == 0.0
    assert command[0] > 0.01 / T  # holding it would cross the limit
    # A stale frame: the joints have moved to 0.01 rad inside the limit of joint 0.
    q = Q0.copy()
    q[0] = limits[0, 1] - 0.01
    (held,) = run_updates(c, ctx, [5.1], fresh=[0.0], joint_positions=q, **inputs)
    expected = command.copy()
    expected[0] = min(command[0], 0.01 / T)
    np.testing.assert_allclose(held["joint_velocity_command"], expected)
