"""Tests for drake_ibvs.systems.fault_injector: the faults in a sampled feature stream."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.faults import FaultConfig
from drake_ibvs.systems.fault_injector import FaultInjector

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


def _run(faults: list[FaultConfig], frames: int = 20) -> dict[str, np.ndarray]:
    """What a system updating at k T (k = 1..frames) reads from the injector."""
    builder = DiagramBuilder()
    source = builder.AddSystem(_FrameSource())
    injector = builder.AddSystem(FaultInjector(M, faults, PERIOD, seed=1))
    for name in ("features", "visibility"):
        builder.Connect(source.GetOutputPort(name), injector.GetInputPort(name))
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


def test_bad_arguments_raise() -> None:
    with pytest.raises(DrakeIbvsError, match="period"):
        FaultInjector(M, [], period=0.0)
    with pytest.raises(DrakeIbvsError, match="resolve"):
        FaultInjector(M, [FaultConfig(start_fraction=0.4)])
    with pytest.raises(DrakeIbvsError, match="beyond"):
        FaultInjector(M, [FaultConfig(start=1.0, leds=[3])])
