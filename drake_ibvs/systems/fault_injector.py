"""FaultInjector: sensor and estimator faults between the feature source and the servo.

The faults are :class:`drake_ibvs.faults.FaultConfig` s; :func:`drake_ibvs.faults.apply_faults`
does the work (tested alone). Ports (M LEDs):

* input ``features`` (4M), ``visibility`` (2M): the feature source's outputs;
* input ``plan_timing`` (2, optional): [start, duration] of the planned trajectory (s), NaN
  until it exists; places the faults given as ``start_fraction`` of the plan (they stay
  inactive while it is unknown or unconnected);
* output ``features`` (4M), ``visibility`` (2M): the same after the faults;
* output ``fresh`` (1): 1.0 when the frame is new, 0.0 when it is a held copy (frame drop);
* output ``estimator_reset`` (1): 1.0 on the frame at which the Jacobian estimate is thrown
  away (for the estimator's and the controller's ``reset`` inputs), else 0.0.

No added latency. The project's feature sources output their discrete state, so between two
camera samples (and at a sample instant, before the update) the input is the frame sampled one
period earlier. The outputs are computed from the input and the injector's discrete state
(frame counter, last fresh frame), not from time, and are cached between samples; the periodic
update (offset 0, the camera period) counts the frame the input shows and holds it when it
was fresh. A system updating at k T thus sees frame k - 1, sampled at (k - 1) T, with the
faults whose window holds (k - 1) T. With no fault active the outputs equal the inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.faults import FaultConfig, FrameEffect, apply_faults, plan_faults
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem

__all__ = ["FaultInjector"]


class FaultInjector(NoWitnessLeafSystem):
    """Apply a fault list to a stereo feature stream (module docstring).

    Args:
        num_points: M >= 1 LEDs.
        faults: the faults; those without ``start`` are placed on the plan (``plan_timing``).
        period: the camera period (s).
        seed: seeds the faults' random choices and burst noise (non-negative integer).
    """

    def __init__(
        self,
        num_points: int,
        faults: Sequence[FaultConfig] = (),
        period: float = 0.1,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise DrakeIbvsError(f"The camera period must be > 0 (s), got {period}.")
        self._plans = plan_faults(faults, num_points, seed, allow_plan_fractions=True)
        self._uses_plan = any(plan.config.start is None for plan in self._plans)
        self._num_points = int(num_points)
        self._period = float(period)
        self._seed = int(seed)
        m = self._num_points
        self._features_in = self.DeclareVectorInputPort("features", 4 * m)
        self._visibility_in = self.DeclareVectorInputPort("visibility", 2 * m)
        self._plan_timing_in = self.DeclareVectorInputPort("plan_timing", 2)
        # [frames counted so far], then the last fresh frame after the faults [s (4M), vis (2M)]
        self._counter_index = self.DeclareDiscreteState(1)
        self._held_index = self.DeclareDiscreteState(np.r_[np.full(4 * m, np.nan), np.zeros(2 * m)])
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        prerequisites = {
            self.input_port_ticket(self._features_in.get_index()),
            self.input_port_ticket(self._visibility_in.get_index()),
            self.input_port_ticket(self._plan_timing_in.get_index()),
            self.xd_ticket(),
        }
        for name, size, calc in (
            ("features", 4 * m, self._calc_features),
            ("visibility", 2 * m, self._calc_visibility),
            ("fresh", 1, self._calc_fresh),
            ("estimator_reset", 1, self._calc_reset),
        ):
            self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=prerequisites)

    @property
    def num_points(self) -> int:
        """M."""
        return self._num_points

    @property
    def faults(self) -> tuple[FaultConfig, ...]:
        """The faults, as validated."""
        return tuple(plan.config for plan in self._plans)

    def _effect(self, context: Context) -> FrameEffect:
        """The frame the input shows now (its sample index is the frame counter minus 1)."""
        m = self._num_points
        frame = int(context.get_discrete_state(self._counter_index).GetAtIndex(0)) - 1
        held = context.get_discrete_state(self._held_index).get_value()
        s = self._features_in.Eval(context)
        visible = self._visibility_in.Eval(context)
        if frame < 0 or not self._plans:
            return FrameEffect(s, visible, True, False)
        timing = None
        if self._uses_plan and self._plan_timing_in.HasValue(context):
            timing = tuple(float(x) for x in self._plan_timing_in.Eval(context))
        return apply_faults(
            self._plans,
            frame,
            self._period,
            s,
            visible,
            held[: 4 * m],
            held[4 * m :],
            self._seed,
            timing,
        )

    def _calc_features(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._effect(context).features)

    def _calc_visibility(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._effect(context).visibility)

    def _calc_fresh(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._effect(context).fresh else 0.0)

    def _calc_reset(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._effect(context).reset else 0.0)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        effect = self._effect(context)
        count = context.get_discrete_state(self._counter_index).GetAtIndex(0)
        discrete_state.set_value(self._counter_index, [count + 1.0])
        if effect.fresh:
            discrete_state.set_value(self._held_index, np.r_[effect.features, effect.visibility])
