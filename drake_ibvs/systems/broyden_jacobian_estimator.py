"""BroydenJacobianEstimator: the on-line image-Jacobian estimate as a sampled Drake system.

A thin adapter over :func:`drake_ibvs.control.broyden_update` and
:func:`drake_ibvs.control.rls_update` (Park & Chung 2003, Sec. II after eq. 12; docs/design.md §2).

Ports (M feature points, N joints):

* input ``features`` (4M): s = [u_L1, v_L1, ..., u_LM, v_LM, u_R1, ..., v_RM] (pixels), NaN for
  invisible points;
* input ``q`` (N): measured joint positions (rad);
* input ``reexploring`` (1, optional): the controller's flag; when it rises to
  ``REEXPLORING_TO_REFIT`` the estimator fits J afresh to the next ``refit_steps`` updates, to
  ``REEXPLORING_TO_RESTART`` it starts J over as a reset does (below);
* input ``fresh`` (1, optional): 0.0 when the features are a held copy of an older frame
  (``FaultInjector``); such samples make no update (unconnected: every frame is fresh);
* input ``reset`` (1, optional): 1.0 throws J away (back to ``initial_jacobian``) and learns
  it again as the run began (``FaultInjector``'s ``estimator_reset``; unconnected: never);
* output ``jacobian`` (4M * N): the estimate J, row-major (``J.reshape(4 * M, N)``).

Discrete state, two groups: ``J`` (4M N, the output) and the estimator's memory, one vector
laid out as P (N N), s_prev (4M), q_prev (N), q_hold (N), then the flags have_prev, have_hold,
fitted (the updates made by the running fit), fit_steps (its length), reexploring (the
input's last value) and rejected (points gated so far) — one vector, because each group costs
a read and a write per update.
Every ``period`` s: with ds = s - s_prev and dq = q - q_prev, update J (and P); then (s, q)
become the previous sample. If |dq| < ``min_joint_step`` the update is skipped and the
previous sample is *kept*, so that a slow motion is still measured over a longer baseline.

Initial fit. The first ``initial_fit_steps`` updates (normally the 2N exploratory moves,
``ExplorationSchedule.num_moves``) are recursive least squares without forgetting, whatever
the method: from J_0 and P_0 = p I with p large this is the batch least-squares fit of J to
those increments, so the out and back moves of each joint average their pixel noise. The
method's own update takes over afterwards. Without it a partial Broyden step (alpha < 1, the
noise-averaging setting) leaves the first J short by (1 - alpha)^2 of the finite differences
(0.49 at alpha = 0.3). The paper scenarios keep that: at their +-3 px it converged in view more
often (their YAML, benchmarks/README.md "tasks.py").

Refit. A re-exploration (the ``reexploring`` input rising,
:class:`~drake_ibvs.control.exploration.Reexploration`) starts such a fit again: P = p I, the
current sample becomes the first of the new moves, and the next ``refit_steps`` updates fit J
to them alone. A re-exploration that starts the estimate over (the flag rising to
``REEXPLORING_TO_RESTART``: a stall at the goal) begins as a reset does, below.

Updates it cannot trust are skipped:

* rows of points not seen now or at the previous sample (NaN in ds, left unchanged);
* stale frames (``fresh`` < 0.5): no update, the previous sample is kept;
* tiny joint motions (|dq| < ``min_joint_step``);
* secants within the pixel noise (``min_image_step_px`` > 0): outside the exploratory moves
  (before ``exploration_end``) and a fit (a re-exploration's moves), an update whose measured
  change ds has an RMS over the points seen under ``min_image_step_px`` is skipped and the
  previous sample kept. Near the goal the arm jitters with the pixel noise; such a secant is
  mostly noise (at U[-3, 3] px a difference of two frames has an RMS of ~2.5 px per
  coordinate, against the ~1.5 px that 0.05 rad moves along the weakest joint direction) and
  bends J where it is weakest;
* outliers (``innovation_gate`` = k > 0): outside a fit, the innovation of point p, the pixel
  length e_p of its two rows of ds - J dq, is compared with the median over the points seen,
  and the rows of every point with e_p > max(k median, ``innovation_floor_px``) are skipped in
  that update. A point that jumps (a reflection taken for it, a burst) then does not bend J,
  while a J that is wrong everywhere (large innovations on all points) is still corrected.
  The median of the points of the same update is the robust scale: with M = 5 LEDs in two
  images one outlier moves it little. During a fit from exploration J is unknown and the gate
  is off.

Reset (``reset`` >= 0.5): J = ``initial_jacobian`` and P = p I, and J is learnt again as the
run began: a least-squares fit of the next ``initial_fit_steps`` updates, then the method's own
(from the first update when 0). With partial Broyden steps that is the short J of the start,
which moves the arm along the weakest joint directions at about the gain's pace; a
least-squares fit of the same moves at +-3 px inflates the weakest singular value and turns
its direction, and the arm then barely moves along it (benchmarks/README.md, "faults.py").
The controller's ``reset`` input starts a re-exploration at the same sample; its rising
``reexploring`` one period later restarts the fit at the first sample of the moves.

Sampling assumption: the features and the joint reading paired in an update must describe
the same instant, otherwise ds and dq belong to different motions (fatal during the single-joint
exploration). The project's feature sources (``ProjectedStereoFeatures``,
``StereoFeatureExtractor``) output their discrete state, i.e. at update time kT they show the
image sampled at (k-1)T. Use ``q_delay_periods=1`` with them: the estimator then pairs the
features with the q it read one period earlier (held in q_hold). ``q_delay_periods=0`` is for
features computed directly from the plant at the sample instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from drake_ibvs.control.exploration import REEXPLORING_TO_RESTART
from drake_ibvs.control.jacobian_update import (
    DEFAULT_FORGETTING,
    DEFAULT_INITIAL_COVARIANCE,
    DEFAULT_INNOVATION_FLOOR_PX,
    DEFAULT_MIN_COVARIANCE,
    DEFAULT_MIN_JOINT_STEP,
    broyden_update_unchecked,
    gate_innovations,
    rls_update_unchecked,
)
from drake_ibvs.control.modes import ESTIMATOR_METHODS
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem

__all__ = ["BroydenJacobianEstimator"]


class BroydenJacobianEstimator(NoWitnessLeafSystem):
    """Sampled Broyden / RLS-with-forgetting estimator of the (4M, N) image Jacobian.

    Args:
        num_points: M >= 1 feature points (per image).
        num_joints: N >= 1.
        method: "rls" (default; the paper's least squares with forgetting factor, ref. [8]) or
            "broyden" (rank-1 secant update, ref. [15]).
        forgetting: rho in (0, 1] for "rls".
        period: sample period (s), the camera period.
        initial_jacobian: (4M, N) or (4M N,) initial J; zeros by default (filled in by the
            exploratory motions).
        initial_covariance: p > 0, P_0 = p I (rad^-2), for "rls" and the initial fit (large:
            the fit is then the least-squares fit of the increments alone).
        max_covariance: eigenvalue cap of P (rad^-2); defaults to ``initial_covariance``.
        min_joint_step: no update while |dq| < this (rad).
        broyden_step: alpha in (0, 1] for "broyden".
        initial_fit_steps: K >= 0, the first K updates fit J by least squares (module
            docstring); 0 = the method's update from the start.
        q_delay_periods: 0 or 1, the latency (in periods) of ``features`` relative to ``q``
            (module docstring); 1 for the project's sampled feature sources.
        refit_steps: K >= 0, the length of the fit a re-exploration starts (normally
            ``ExplorationSchedule.num_moves``); 0 = ``reexploring`` is ignored.
        innovation_gate: k >= 0 of the outlier gate (module docstring); 0 = no gate.
        innovation_floor_px: innovations up to this (pixels, >= 0) always pass the gate.
        min_image_step_px: skip updates whose RMS image change is under this (pixels, >= 0;
            module docstring); 0 = no such test.
        exploration_end: the time (s) the initial exploratory moves end; the image-step test
            applies from then on.
    """

    def __init__(
        self,
        num_points: int,
        num_joints: int = 6,
        method: str = "rls",
        forgetting: float = DEFAULT_FORGETTING,
        period: float = 0.1,
        initial_jacobian: np.ndarray | None = None,
        initial_covariance: float = DEFAULT_INITIAL_COVARIANCE,
        max_covariance: float | None = None,
        min_joint_step: float = DEFAULT_MIN_JOINT_STEP,
        broyden_step: float = 1.0,
        initial_fit_steps: int = 0,
        q_delay_periods: int = 0,
        refit_steps: int = 0,
        innovation_gate: float = 0.0,
        innovation_floor_px: float = DEFAULT_INNOVATION_FLOOR_PX,
        min_image_step_px: float = 0.0,
        exploration_end: float = 0.0,
    ) -> None:
        super().__init__()
        if int(num_points) != num_points or num_points < 1:
            raise DrakeIbvsError(f"num_points must be a positive integer, got {num_points}.")
        if int(num_joints) != num_joints or num_joints < 1:
            raise DrakeIbvsError(f"num_joints must be a positive integer, got {num_joints}.")
        if method not in ESTIMATOR_METHODS:
            raise DrakeIbvsError(f"method must be one of {ESTIMATOR_METHODS}, got {method!r}.")
        if not 0.0 < forgetting <= 1.0:
            raise DrakeIbvsError(f"The forgetting factor must be in (0, 1], got {forgetting}.")
        if not (np.isfinite(period) and period > 0.0):
            raise DrakeIbvsError(f"The sample period must be > 0 (s), got {period}.")
        if not (np.isfinite(initial_covariance) and initial_covariance > DEFAULT_MIN_COVARIANCE):
            raise DrakeIbvsError(
                f"initial_covariance must be > {DEFAULT_MIN_COVARIANCE}, got {initial_covariance}."
            )
        if max_covariance is None:
            max_covariance = initial_covariance
        if not max_covariance >= initial_covariance:
            raise DrakeIbvsError(
                f"max_covariance ({max_covariance}) must be >= initial_covariance "
                f"({initial_covariance})."
            )
        if not min_joint_step >= 0.0:
            raise DrakeIbvsError(f"min_joint_step must be >= 0 (rad), got {min_joint_step}.")
        if not 0.0 < broyden_step <= 1.0:
            raise DrakeIbvsError(f"broyden_step must be in (0, 1], got {broyden_step}.")
        if int(initial_fit_steps) != initial_fit_steps or initial_fit_steps < 0:
            raise DrakeIbvsError(
                f"initial_fit_steps must be a non-negative integer, got {initial_fit_steps}."
            )
        if int(refit_steps) != refit_steps or refit_steps < 0:
            raise DrakeIbvsError(f"refit_steps must be a non-negative integer, got {refit_steps}.")
        if not (np.isfinite(innovation_gate) and innovation_gate >= 0.0):
            raise DrakeIbvsError(
                f"innovation_gate must be >= 0 (0 = no gate), got {innovation_gate}."
            )
        if not (np.isfinite(innovation_floor_px) and innovation_floor_px >= 0.0):
            raise DrakeIbvsError(
                f"innovation_floor_px must be >= 0 (pixels), got {innovation_floor_px}."
            )
        if not (np.isfinite(min_image_step_px) and min_image_step_px >= 0.0):
            raise DrakeIbvsError(
                f"min_image_step_px must be >= 0 (pixels, 0 = no test), got {min_image_step_px}."
            )
        if not np.isfinite(exploration_end):
            raise DrakeIbvsError(f"exploration_end must be finite (s), got {exploration_end}.")
        if q_delay_periods not in (0, 1):
            raise DrakeIbvsError(
                f"q_delay_periods must be 0 (features sampled with q) or 1 (features one "
                f"period late, as from a state-output extractor), got {q_delay_periods}."
            )

        self._num_points = int(num_points)
        self._num_joints = int(num_joints)
        self._num_features = 4 * self._num_points
        self._method = method
        self._forgetting = float(forgetting)
        self._period = float(period)
        self._max_covariance = float(max_covariance)
        self._min_joint_step = float(min_joint_step)
        self._broyden_step = float(broyden_step)
        self._initial_fit_steps = int(initial_fit_steps)
        self._q_delay_periods = int(q_delay_periods)
        self._refit_steps = int(refit_steps)
        self._innovation_gate = float(innovation_gate)
        self._innovation_floor_px = float(innovation_floor_px)
        self._min_image_step = float(min_image_step_px)
        self._exploration_end = float(exploration_end)
        self._initial_P = (initial_covariance * np.eye(self._num_joints)).ravel()  # P_0 = p I
        shape = (self._num_features, self._num_joints)

        if initial_jacobian is None:
            J0 = np.zeros(shape)
        else:
            J0 = np.asarray(initial_jacobian, dtype=float)
            if J0.size != shape[0] * shape[1]:
                raise DrakeIbvsError(
                    f"initial_jacobian must have {shape} = {shape[0] * shape[1]} entries, "
                    f"got shape {J0.shape}."
                )
            J0 = J0.reshape(shape)
            if not np.all(np.isfinite(J0)):
                raise DrakeIbvsError("initial_jacobian must be finite.")
        self._J0 = J0.ravel().copy()

        self._features_port = self.DeclareVectorInputPort("features", self._num_features)
        self._q_port = self.DeclareVectorInputPort("q", self._num_joints)
        self._reexploring_port = self.DeclareVectorInputPort("reexploring", 1)
        self._fresh_port = self.DeclareVectorInputPort("fresh", 1)
        self._reset_port = self.DeclareVectorInputPort("reset", 1)
        self._J_index = self.DeclareDiscreteState(J0.ravel())
        self._memory = _MemoryLayout.of(self._num_features, self._num_joints)
        memory = np.zeros(self._memory.size)
        memory[self._memory.P] = self._initial_P
        memory[self._memory.fit_steps] = self._initial_fit_steps
        self._memory_index = self.DeclareDiscreteState(memory)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self._jacobian_port = self.DeclareStateOutputPort("jacobian", self._J_index)

    @property
    def num_points(self) -> int:
        """M."""
        return self._num_points

    @property
    def num_joints(self) -> int:
        """N."""
        return self._num_joints

    @property
    def method(self) -> str:
        """The update method, "rls" or "broyden"."""
        return self._method

    @property
    def period(self) -> float:
        """Sample period (s)."""
        return self._period

    def jacobian(self, context: Context) -> np.ndarray:
        """The current estimate J, (4M, N), read from ``context``'s state."""
        return (
            context.get_discrete_state(self._J_index)
            .get_value()
            .reshape(self._num_features, self._num_joints)
            .copy()
        )

    def covariance(self, context: Context) -> np.ndarray:
        """The current RLS covariance P, (N, N) (for "broyden", changed by the initial fit
        only)."""
        memory = context.get_discrete_state(self._memory_index).get_value()
        return memory[self._memory.P].reshape(self._num_joints, self._num_joints).copy()

    def rejected_points(self, context: Context) -> int:
        """How many point measurements the innovation gate has skipped in ``context``."""
        memory = context.get_discrete_state(self._memory_index).get_value()
        return int(memory[self._memory.rejected])

    def _within_noise(self, context: Context, ds: np.ndarray) -> bool:
        """Whether ds (4M,) is a secant within the pixel noise that the image-step test skips
        (module docstring): after the initial exploration, its RMS under the bound. (The
        caller leaves a fit, and so a re-exploration's, out of the test.)"""
        if context.get_time() < self._exploration_end - 1e-9:
            return False
        seen = ds[np.isfinite(ds)]
        return bool(seen.size) and math.sqrt(seen @ seen / seen.size) < self._min_image_step

    def _start_fit(self, memory: np.ndarray, fit_steps: int) -> None:
        """P = p I, and from this sample on the next ``fit_steps`` updates fit J by least
        squares (0: the method's own updates)."""
        layout = self._memory
        memory[layout.P] = self._initial_P
        memory[layout.fitted] = 0.0
        memory[layout.fit_steps] = fit_steps
        memory[layout.have_prev] = 0.0

    def _start_over(self, memory: np.ndarray, discrete_state: DiscreteValues) -> None:
        """J = ``initial_jacobian``, learnt again from this sample as the run began."""
        discrete_state.set_value(self._J_index, self._J0)
        self._start_fit(memory, self._initial_fit_steps)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        layout = self._memory
        memory = context.get_discrete_state(self._memory_index).get_value().copy()
        s = np.asarray(self._features_port.Eval(context), dtype=float)
        q_now = np.asarray(self._q_port.Eval(context), dtype=float)
        if self._q_delay_periods == 0:
            q = q_now
        elif memory[layout.have_hold] > 0.5:
            q = memory[layout.q_hold].copy()
        else:  # first update with a delayed pairing: nothing to pair the features with yet
            q = None
        memory[layout.q_hold] = q_now
        memory[layout.have_hold] = 1.0
        if self._refit_steps and self._reexploring_port.HasValue(context):
            reexploring = self._reexploring_port.Eval(context)[0]
            if reexploring > 0.5 and memory[layout.reexploring] < 0.5:
                # This sample starts the new moves (module docstring).
                if reexploring > REEXPLORING_TO_RESTART - 0.5:
                    self._start_over(memory, discrete_state)
                else:
                    self._start_fit(memory, self._refit_steps)
            memory[layout.reexploring] = reexploring
        if self._reset_port.HasValue(context) and self._reset_port.Eval(context)[0] > 0.5:
            self._start_over(memory, discrete_state)  # throw J away (module docstring)
        if self._fresh_port.HasValue(context) and self._fresh_port.Eval(context)[0] < 0.5:
            q = None  # a held frame: nothing new to learn from, keep the previous sample
        if q is None:
            discrete_state.set_value(self._memory_index, memory)
            return

        n = self._num_joints
        s_prev, q_prev = memory[layout.s_prev], memory[layout.q_prev]
        take_sample = True
        if memory[layout.have_prev] > 0.5:
            dq = q - q_prev
            step = math.sqrt(dq @ dq)
            take_sample = math.isfinite(step) and step >= self._min_joint_step
            fitted = memory[layout.fitted]
            fitting = fitted < memory[layout.fit_steps]
            if take_sample and self._min_image_step > 0.0 and not fitting:
                take_sample = not self._within_noise(context, s - s_prev)
            if take_sample:
                ds = s - s_prev
                J = self.jacobian(context)
                if self._innovation_gate > 0.0 and not fitting:
                    ds, rejected = gate_innovations(
                        J, ds, dq, self._innovation_gate, self._innovation_floor_px
                    )
                    memory[layout.rejected] += rejected
                if fitting or self._method == "rls":
                    J, P = rls_update_unchecked(
                        J,
                        memory[layout.P].reshape(n, n),
                        ds,
                        dq,
                        1.0 if fitting else self._forgetting,
                        self._max_covariance,
                        DEFAULT_MIN_COVARIANCE,
                    )
                    memory[layout.P] = P.ravel()
                else:
                    J = broyden_update_unchecked(J, ds, dq, self._broyden_step)
                if fitting and np.isfinite(ds).any():
                    memory[layout.fitted] = fitted + 1.0
                discrete_state.set_value(self._J_index, J.ravel())

        # Otherwise keep the previous sample: a slow motion is measured over a longer baseline.
        if take_sample:
            memory[layout.s_prev] = s
            memory[layout.q_prev] = q
            memory[layout.have_prev] = 1.0
        discrete_state.set_value(self._memory_index, memory)


@dataclass(frozen=True)
class _MemoryLayout:
    """Where each part of the estimator's memory vector lies (module docstring)."""

    P: slice
    s_prev: slice
    q_prev: slice
    q_hold: slice
    have_prev: int
    have_hold: int
    fitted: int
    fit_steps: int
    reexploring: int
    rejected: int
    size: int

    @classmethod
    def of(cls, num_features: int, num_joints: int) -> _MemoryLayout:
        """The layout for 4M = ``num_features`` features and N = ``num_joints`` joints."""
        ends = np.cumsum([num_joints * num_joints, num_features, num_joints, num_joints])
        P, s_prev, q_prev, q_hold = (
            slice(int(a), int(b)) for a, b in zip(np.r_[0, ends[:-1]], ends, strict=True)
        )
        flags = int(ends[-1])
        return cls(P, s_prev, q_prev, q_hold, *range(flags, flags + 6), flags + 6)
