"""Tests for drake_ibvs.systems.fault_injector: the faults in a sampled feature stream."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource, Integrator

from drake_ibvs.control import ExplorationSchedule
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.faults import FaultConfig
from drake_ibvs.systems.broyden_jacobian_estimator import BroydenJacobianEstimator
from drake_ibvs.systems.fault_injector import FaultInjector
from drake_ibvs.systems.ibvs_controller import IbvsController

M = 3
PERIOD = 0.1


class _FrameSource(LeafSystem):
    """A sampled feature source like the project's: after the update at k T its state output
    shows frame k, every coordinate equal to 100 + k."""

    def __init__(self) -> None:
        super().__init__()
        self._s = self.DeclareDiscreteState(np.full(4 * M, np.nan))
        self._vis = self.DeclareDiscreteState(np.zeros(2 * M))
        self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, self._update)
        self.DeclareStateOutputPort("features", self._s)
        self.DeclareStateOutputPort("visibility", self._vis)

    def _update(self, context, state) -> None:
        k = round(context.get_time() / PERIOD)
        state.set_value(self._s, np.full(4 * M, 100.0 + k))
        state.set_value(self._vis, np.ones(2 * M))


def _run(
    faults: list[FaultConfig], frames: int = 20, plan_timing: list[float] | None = None
) -> dict[str, np.ndarray]:
    """What a system updating at k T (k = 1..frames) reads from the injector."""
    builder = DiagramBuilder()
    source = builder.AddSystem(_FrameSource())
    injector = builder.AddSystem(FaultInjector(M, faults, PERIOD, seed=1))
    for name in ("features", "visibility"):
        builder.Connect(source.GetOutputPort(name), injector.GetInputPort(name))
    if plan_timing is not None:
        timing = builder.AddSystem(ConstantVectorSource(np.asarray(plan_timing, dtype=float)))
        builder.Connect(timing.get_output_port(), injector.GetInputPort("plan_timing"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = injector.GetMyContextFromRoot(simulator.get_mutable_context())
    seen: dict[str, list] = {"features": [], "visibility": [], "fresh": [], "estimator_reset": []}
    for k in range(1, frames + 1):
        # Just before k T the outputs are what a system updating at k T reads.
        simulator.AdvanceTo(k * PERIOD - 1e-6)
        for name, values in seen.items():
            values.append(injector.GetOutputPort(name).Eval(context).copy())
    return {name: np.array(values) for name, values in seen.items()}


def test_without_faults_the_stream_passes_unchanged_and_without_delay() -> None:
    out = _run([])
    # At k T a system reads frame k - 1, the source's own output: no added latency.
    np.testing.assert_array_equal(out["features"][:, 0], 100.0 + np.arange(20))
    assert np.all(out["fresh"] == 1.0) and np.all(out["estimator_reset"] == 0.0)


def test_each_fault_hits_the_frames_of_its_window() -> None:
    faults = [
        FaultConfig(kind="dropout", start=0.5, duration=0.3, leds=[1], cameras="left"),
        FaultConfig(kind="frame_drop", start=1.0, duration=0.3),
        FaultConfig(kind="estimator_reset", start=1.5),
        FaultConfig(kind="outlier", start=1.7, duration=0.2, leds=[0], offset_px=40.0),
    ]
    out = _run(faults)
    frame = np.arange(20)  # the frame read at (k + 1) T
    hidden = out["visibility"][:, 1] == 0.0
    np.testing.assert_array_equal(np.flatnonzero(hidden), [5, 6, 7])
    assert np.all(np.isnan(out["features"][hidden][:, 2:4]))
    assert np.all(out["visibility"][:, 0] == 1.0)
    stale = out["fresh"][:, 0] == 0.0
    np.testing.assert_array_equal(np.flatnonzero(stale), [10, 11, 12])
    np.testing.assert_array_equal(out["features"][stale][:, 0], 109.0)  # held frame 9
    np.testing.assert_array_equal(np.flatnonzero(out["estimator_reset"][:, 0]), [15])
    jump = np.linalg.norm(out["features"][:, 0:2] - (100.0 + frame[:, None]), axis=1)
    np.testing.assert_allclose(jump[[17, 18]], 40.0)
    assert np.all(jump[frame < 17][~stale[frame < 17]] == 0.0)


def test_a_fault_placed_on_the_plan_starts_when_the_plan_timing_says() -> None:
    fault = FaultConfig(kind="dropout", start_fraction=0.5, duration=0.3, leds=[0])
    # A plan from 0.6 s lasting 1.0 s: the fault hits the frames sampled in [1.1, 1.4) s.
    out = _run([fault], plan_timing=[0.6, 1.0])
    np.testing.assert_array_equal(np.flatnonzero(out["visibility"][:, 0] == 0.0), [11, 12, 13])
    for timing in (None, [np.nan, np.nan]):  # no plan (yet): the fault does not happen
        assert np.all(_run([fault], plan_timing=timing)["visibility"] == 1.0)


def test_bad_arguments_raise() -> None:
    with pytest.raises(DrakeIbvsError, match="period"):
        FaultInjector(M, [], period=0.0)
    with pytest.raises(DrakeIbvsError, match="beyond"):
        FaultInjector(M, [FaultConfig(start=1.0, leds=[3])])


# --- Each fault in a short closed loop: a linear "plant" s = J_true q + s0 -------------------

N = 6
M_LOOP = 5


def _loop(faults: list[FaultConfig], guards: bool = True):
    rng = np.random.default_rng(0)
    J_true = rng.normal(scale=200.0, size=(4 * M_LOOP, N))
    s0 = rng.uniform(50.0, 250.0, size=4 * M_LOOP)
    q0 = np.zeros(N)
    q_star = np.array([0.1, -0.1, 0.15, 0.2, -0.1, 0.1])
    schedule = ExplorationSchedule(amplitude_rad=0.05, period=PERIOD)
    builder = DiagramBuilder()
    integrator = builder.AddSystem(Integrator(N))
    plant = builder.AddSystem(AffineSystem(D=J_true, y0=s0))
    injector = builder.AddSystem(FaultInjector(M_LOOP, faults, PERIOD, seed=2))
    visible = builder.AddSystem(ConstantVectorSource(np.ones(2 * M_LOOP)))
    estimator = builder.AddSystem(
        BroydenJacobianEstimator(
            M_LOOP,
            N,
            method="rls",
            period=PERIOD,
            initial_fit_steps=schedule.num_moves,
            refit_steps=schedule.num_moves,
            innovation_gate=4.0 if guards else 0.0,
        )
    )
    controller = builder.AddSystem(
        IbvsController(
            M_LOOP,
            period=PERIOD,
            exploration=schedule,
            max_joint_velocity=None,
            min_points_per_camera=3 if guards else 0,
        )
    )
    reference = builder.AddSystem(ConstantVectorSource(J_true @ q_star + s0))
    rate = builder.AddSystem(ConstantVectorSource(np.zeros(4 * M_LOOP)))
    builder.Connect(integrator.get_output_port(), plant.get_input_port())
    builder.Connect(plant.get_output_port(), injector.GetInputPort("features"))
    builder.Connect(visible.get_output_port(), injector.GetInputPort("visibility"))
    s = injector.GetOutputPort("features")
    builder.Connect(s, estimator.GetInputPort("features"))
    builder.Connect(integrator.get_output_port(), estimator.GetInputPort("q"))
    builder.Connect(s, controller.GetInputPort("features"))
    builder.Connect(reference.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(rate.get_output_port(), controller.GetInputPort("reference_rate"))
    builder.Connect(estimator.GetOutputPort("jacobian"), controller.GetInputPort("jacobian"))
    builder.Connect(controller.GetOutputPort("reexploring"), estimator.GetInputPort("reexploring"))
    for name, port in (("fresh", "fresh"), ("estimator_reset", "reset")):
        builder.Connect(injector.GetOutputPort(name), estimator.GetInputPort(port))
        builder.Connect(injector.GetOutputPort(name), controller.GetInputPort(port))
    builder.Connect(controller.GetOutputPort("joint_velocity_command"), integrator.get_input_port())
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    integrator.set_integral_value(integrator.GetMyMutableContextFromRoot(root), q0)
    log = []
    for k in range(1, 81):
        simulator.AdvanceTo(k * PERIOD)
        log.append(integrator.get_output_port().Eval(integrator.GetMyContextFromRoot(root)))
    J = estimator.jacobian(estimator.GetMyContextFromRoot(root))
    return np.array(log), q_star, J, J_true


@pytest.mark.parametrize(
    "fault",
    [
        FaultConfig(kind="dropout", start=2.0, duration=1.0, count=2),
        FaultConfig(kind="dropout", start=2.0, duration=1.0, count=3, cameras="left"),
        FaultConfig(kind="outlier", start=2.0, duration=0.5, offset_px=40.0),
        FaultConfig(kind="frame_drop", start=2.0, duration=0.3),
        FaultConfig(kind="noise_burst", start=2.0, duration=0.5, amplitude_px=10.0),
        FaultConfig(kind="estimator_reset", start=2.0),
    ],
    ids=lambda f: f.kind + ("_left3" if f.cameras == "left" else ""),
)
def test_each_fault_leaves_a_short_servo_converging(fault: FaultConfig) -> None:
    q, q_star, J, J_true = _loop([fault])
    assert np.max(np.abs(q[-1] - q_star)) < 1e-3
    if fault.kind != "noise_burst":  # a burst on every point is no outlier: J takes it in
        np.testing.assert_allclose(J, J_true, atol=1e-3 * np.abs(J_true).max())


def test_without_the_gate_one_outlier_bends_the_estimate() -> None:
    fault = FaultConfig(kind="outlier", start=2.0, duration=0.5, offset_px=40.0)
    _, _, J_off, J_true = _loop([fault], guards=False)
    _, _, J_on, _ = _loop([fault], guards=True)
    error_off = np.abs(J_off - J_true).max()
    error_on = np.abs(J_on - J_true).max()
    assert error_on < 0.1 * error_off
