"""ImageTrajectoryPlanner: the Park & Chung planner as a sampled Drake system.

A thin adapter over :func:`drake_ibvs.geometry.plan_trajectory` and
:class:`drake_ibvs.control.timing.ImageTrajectory` (docs/design.md §2-3).

Ports (M feature points):

* input ``features`` (4M): s = [u_L1, v_L1, ..., u_LM, v_LM, u_R1, ..., v_RM] (pixels), NaN for
  invisible points;
* input ``hold`` (1, optional): while 1.0 (sampled each period) s*(t) stands still and
  ds*/dt is 0; afterwards the reference goes on from where it stood, later by the time held
  (the controller's ``hold_reference``);
* input ``fresh`` (1, optional): 0.0 while ``features`` repeats an old frame (a lost frame);
  with a ``pace``, it counts as a fault, and the pace is not judged on a stale frame;
* output ``reference`` (4M): s*(t) (pixels); NaN until the plan exists ("not ready");
* output ``reference_rate`` (4M): ds*/dt (pixels/s); NaN until the plan exists.
* output ``plan_timing`` (2): [t0, duration] of the planned trajectory (s), NaN before the
  plan; places faults given as a fraction of the plan (``drake_ibvs.faults``).

The outputs depend on time and state only (no direct feed-through).

Every ``period`` s (offset 0) a periodic unrestricted update reads ``features`` and updates the
abstract state (an immutable :class:`PlannerMemory`):

1. the first sample with every feature finite is the initial image s_0. The project's feature
   systems output the previous period's sample (all NaN at t = 0), so s_0 normally arrives at
   t = period and shows the arm at t = 0.
2. every later sample before ``plan_time`` (the exploration phase, in which the controller moves
   single joints and returns to the start) is an exploration view, unless it has a NaN or lies
   within ``min_view_separation_px`` (max |difference| of any coordinate) of s_0 or of a view
   already kept (exact repeats add nothing). The views lag by one period; that does not matter,
   they are just more rigid poses of the gripper.
3. at the first sample with t >= ``plan_time`` (and s_0 known) the planner runs once:
   ``plan_trajectory(s_0, goal, calibration, extra_poses=views)``, and the
   :class:`ImageTrajectory` with t0 = that sample time is stored. The views are passed as
   ``extra_poses`` (``exploration_views_as="extra_poses"``): the planner then uses them both to
   fix the plane at infinity and, together with the initial and goal points and the given
   ``calibration``, as correspondences for F; beyond ``max_extra_poses`` (the most distinct
   views by greedy farthest-point selection) they serve F only. ``"calibration"`` passes
   them all for F only
   (concatenated after the given calibration). If s_0 is still unknown one period after
   ``plan_time`` (the gripper was never seen whole), or planning fails, a
   :class:`DrakeIbvsError` stops the simulation with the reason.

With a ``pace`` (:class:`~drake_ibvs.control.pacing.TrackingPace`), every period after the plan
also sets how fast s*(t) advances: at the rate r(e) of the RMS tracking error e of the points
seen, |s - s*| against the reference of one period before (the features show the arm then),
always, or (``when="faults"``) from a fault on (a point missing in either image or a stale
frame) until the arm has caught up (r back at 1). ds*/dt is scaled by the same rate, so the
feed-forward stays the reference's true rate.

``reference="direct"`` is the plain IBVS baseline: no planning, s* = goal and ds*/dt = 0 from the
first sample with t >= ``plan_time`` on (NaN before).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, EventStatus, State

from drake_ibvs.analysis.metrics import image_error_rms
from drake_ibvs.control.modes import EXPLORATION_VIEW_USES, REFERENCES
from drake_ibvs.control.pacing import ReferenceClock, TrackingPace
from drake_ibvs.control.timing import (
    DEFAULT_MIN_DURATION,
    DEFAULT_PEAK_FEATURE_SPEED,
    DEFAULT_TABLE_SAMPLES,
    ImageTrajectory,
)
from drake_ibvs.geometry import ESTIMATORS, DrakeIbvsError, PlanResult, plan_trajectory
from drake_ibvs.geometry.validation import as_stereo_points, check_views
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem

__all__ = ["ImageTrajectoryPlanner", "PlannerMemory"]

#: Extra poses beyond the six most distinct exploration views cost planning time and, in the
#: paper's scenarios, accuracy (benchmarks/README.md, "simulation.py"); the rest serve F.
DEFAULT_MAX_EXTRA_POSES = 6
# Relative tolerance (of the period) on "t >= plan_time": periodic event times k T are computed
# in floating point and may land a few ulps on either side of plan_time.
_TIME_TOLERANCE = 1e-6


def _most_distinct(initial: np.ndarray, views: list[np.ndarray], count: int | None) -> list[int]:
    """Indices of `count` of the `(2, M, 2)` views, each farthest from s_0 and those chosen.

    Greedy farthest-point selection in pixels: the views that differ most from the initial
    image and from each other pin the plane at infinity down best.
    """
    if count is None or count >= len(views):
        return list(range(len(views)))
    flat = np.array([view.reshape(-1) for view in views])
    nearest = np.linalg.norm(flat - np.asarray(initial).reshape(-1), axis=1)
    chosen: list[int] = []
    for _ in range(count):
        index = int(np.argmax(nearest))
        chosen.append(index)
        nearest = np.minimum(nearest, np.linalg.norm(flat - flat[index], axis=1))
        nearest[chosen] = -np.inf
    return sorted(chosen)


@dataclass(frozen=True)
class PlannerMemory:
    """The planner's abstract state (immutable; every update stores a new one).

    Attributes:
        initial: (4M,) the measured initial image s_0, or None before it arrived.
        exploration_views: K views (2, M, 2) recorded before ``plan_time``.
        started: the first sample with t >= ``plan_time`` has been processed.
        plan_time: the time the plan was made (t0), or None.
        plan: the planner's result, or None ("direct" mode, or not yet planned).
        trajectory: the time-parameterised reference, or None.
        clock: the trajectory time tau(t) of s*(t) = trajectory(tau(t)), from the plan on
            (None before): its rate is 0 while held, below 1 while paced.
        pacing: a fault was seen and the arm has not caught up since (``pace`` "faults").
    """

    initial: np.ndarray | None = None
    exploration_views: tuple[np.ndarray, ...] = ()
    started: bool = False
    plan_time: float | None = None
    plan: PlanResult | None = None
    trajectory: ImageTrajectory | None = None
    clock: ReferenceClock | None = None
    pacing: bool = False

    def trajectory_time(self, t: float) -> float:
        """The time along the trajectory at simulation time t (s)."""
        return t if self.clock is None else self.clock.at(t)

    @property
    def rate(self) -> float:
        """d tau / dt now: 1 as planned, 0 while held, in between while paced."""
        return 1.0 if self.clock is None else self.clock.rate

    def __deepcopy__(self, memo: dict) -> PlannerMemory:
        # Immutable (every update stores a new one), so Drake's state clones need no copy:
        # deep-copying the plan at every periodic update cost ~0.5 ms per camera period.
        return self


class ImageTrajectoryPlanner(NoWitnessLeafSystem):
    """Samples the features, plans once at ``plan_time`` and outputs s*(t) and ds*/dt.

    Args:
        num_points: M >= 5 gripper points (per image).
        goal_features: (4M,) the goal image s_goal (pixels, finite).
        calibration: (2, N, 2) further left/right correspondences for F, or None.
        plan_time: when to plan (s), after the exploration phase; >= 0.
        period: sample period (s), the camera period.
        views: n, the number of intermediate views of the plan (``PlanResult.views``).
        knot_index: the gripper point that moves on the straight line.
        method: the planner's estimator (None: its default).
        use_exploration_views: record the views before ``plan_time`` and give them to the
            planner.
        exploration_views_as: "extra_poses" (default; also used for F by the planner) or
            "calibration" (for F only).
        max_extra_poses: with "extra_poses", at most this many views (the most distinct
            ones) are extra poses; the others serve F only. None: all of them.
        min_view_separation_px: exploration views within this of s_0 or of a kept view are
            dropped (pixels, >= 0; the default drops only exact repeats).
        peak_feature_speed: v_peak (px/s) of the duration rule
            (:func:`drake_ibvs.control.timing.trajectory_duration`).
        min_duration: T_min (s) of the duration rule.
        duration: a fixed trajectory duration T (s) instead of the rule, or None.
        num_samples: rows of the dense table of the plan (fractions 0..1).
        reference: "planned" (default) or "direct" (s* = goal, the plain IBVS baseline).
        pace: slow s*(t) while the arm falls behind it (module docstring), or None.
    """

    def __init__(
        self,
        num_points: int,
        goal_features: np.ndarray,
        calibration: np.ndarray | None,
        plan_time: float,
        period: float = 0.1,
        views: int = 6,
        knot_index: int = 0,
        method: str | None = None,
        use_exploration_views: bool = True,
        exploration_views_as: str = "extra_poses",
        max_extra_poses: int | None = DEFAULT_MAX_EXTRA_POSES,
        min_view_separation_px: float = 0.5,
        peak_feature_speed: float = DEFAULT_PEAK_FEATURE_SPEED,
        min_duration: float = DEFAULT_MIN_DURATION,
        duration: float | None = None,
        num_samples: int = DEFAULT_TABLE_SAMPLES,
        reference: str = "planned",
        pace: TrackingPace | None = None,
    ) -> None:
        super().__init__()
        if int(num_points) != num_points or num_points < 1:
            raise DrakeIbvsError(f"num_points must be a positive integer, got {num_points}.")
        m = int(num_points)
        goal = np.asarray(goal_features, dtype=np.float64).reshape(-1)
        if goal.shape != (4 * m,):
            raise DrakeIbvsError(
                f"goal_features must have 4M = {4 * m} entries, got {np.size(goal_features)}."
            )
        if not np.all(np.isfinite(goal)):
            raise DrakeIbvsError("goal_features must be finite: every goal point must be seen.")
        if calibration is not None:
            calibration = as_stereo_points(calibration, "calibration")
        if not (np.isfinite(plan_time) and plan_time >= 0.0):
            raise DrakeIbvsError(f"plan_time must be >= 0 (s), got {plan_time}.")
        if not (np.isfinite(period) and period > 0.0):
            raise DrakeIbvsError(f"The sample period must be > 0 (s), got {period}.")
        if reference not in REFERENCES:
            raise DrakeIbvsError(f"reference must be one of {REFERENCES}, got {reference!r}.")
        if exploration_views_as not in EXPLORATION_VIEW_USES:
            raise DrakeIbvsError(
                f"exploration_views_as must be one of {EXPLORATION_VIEW_USES}, "
                f"got {exploration_views_as!r}."
            )
        if not (np.isfinite(min_view_separation_px) and min_view_separation_px >= 0.0):
            raise DrakeIbvsError(
                f"min_view_separation_px must be >= 0 (px), got {min_view_separation_px}."
            )
        if not (np.isfinite(peak_feature_speed) and peak_feature_speed > 0.0):
            raise DrakeIbvsError(
                f"peak_feature_speed must be > 0 (px/s), got {peak_feature_speed}."
            )
        if not (np.isfinite(min_duration) and min_duration > 0.0):
            raise DrakeIbvsError(f"min_duration must be > 0 (s), got {min_duration}.")
        if duration is not None and not (np.isfinite(duration) and duration > 0.0):
            raise DrakeIbvsError(f"duration must be > 0 (s) or None, got {duration}.")
        if int(num_samples) != num_samples or num_samples < 2:
            raise DrakeIbvsError(f"num_samples must be an integer >= 2, got {num_samples}.")
        check_views(views, knot_index, m)
        if method is not None and method not in ESTIMATORS:
            raise DrakeIbvsError(
                f"unknown planner method {method!r}; choose one of {sorted(ESTIMATORS)}."
            )

        self._num_points = m
        self._num_features = 4 * m
        self._goal = goal
        self._calibration = calibration
        self._plan_time = float(plan_time)
        self._period = float(period)
        self._views = int(views)
        self._knot_index = int(knot_index)
        self._method = method
        self._use_exploration = bool(use_exploration_views)
        self._exploration_as = exploration_views_as
        if max_extra_poses is not None and int(max_extra_poses) < 1:
            raise DrakeIbvsError(f"max_extra_poses must be >= 1 or None, got {max_extra_poses!r}.")
        self._max_extra_poses = None if max_extra_poses is None else int(max_extra_poses)
        self._min_separation = float(min_view_separation_px)
        self._peak_speed = float(peak_feature_speed)
        self._min_duration = float(min_duration)
        self._duration = None if duration is None else float(duration)
        self._num_samples = int(num_samples)
        self._reference = reference
        if pace is not None and not isinstance(pace, TrackingPace):
            raise DrakeIbvsError(f"pace must be a TrackingPace or None, got {pace!r}.")
        self._pace = pace
        self._memo: dict[str, tuple[ImageTrajectory, float, np.ndarray]] = {}

        self._features_port = self.DeclareVectorInputPort("features", self._num_features)
        self._hold_port = self.DeclareVectorInputPort("hold", 1)
        self._fresh_port = self.DeclareVectorInputPort("fresh", 1)
        self._memory_index = self.DeclareAbstractState(AbstractValue.Make(PlannerMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)
        prerequisites = {self.time_ticket(), self.abstract_state_ticket(self._memory_index)}
        self._reference_port = self.DeclareVectorOutputPort(
            "reference",
            self._num_features,
            self._calc_reference,
            prerequisites_of_calc=prerequisites,
        )
        self._reference_rate_port = self.DeclareVectorOutputPort(
            "reference_rate",
            self._num_features,
            self._calc_reference_rate,
            prerequisites_of_calc=prerequisites,
        )
        self.DeclareVectorOutputPort(
            "plan_timing",
            2,
            self._calc_plan_timing,
            prerequisites_of_calc={self.abstract_state_ticket(self._memory_index)},
        )

    # ---- configuration

    @property
    def num_points(self) -> int:
        """M."""
        return self._num_points

    @property
    def period(self) -> float:
        """Sample period (s)."""
        return self._period

    @property
    def plan_time(self) -> float:
        """The time from which the planner plans (s)."""
        return self._plan_time

    @property
    def reference_mode(self) -> str:
        """The reference mode: "planned" or "direct"."""
        return self._reference

    @property
    def pace(self) -> TrackingPace | None:
        """The tracking pace, or None (s*(t) as timed, but for ``hold``)."""
        return self._pace

    @property
    def goal_features(self) -> np.ndarray:
        """(4M,) the goal image."""
        return self._goal.copy()

    # ---- state access (logging, plots)

    def get_memory(self, context: Context) -> PlannerMemory:
        """The abstract state of this system in ``context``."""
        return context.get_abstract_state(self._memory_index).get_value()

    def get_plan(self, context: Context) -> PlanResult | None:
        """The planner's result once planned ("planned" mode), else None."""
        return self.get_memory(context).plan

    def get_trajectory(self, context: Context) -> ImageTrajectory | None:
        """The time-parameterised reference once planned, else None."""
        return self.get_memory(context).trajectory

    def get_trajectory_time(self, context: Context) -> float | None:
        """How far along the trajectory s*(t) is at ``context``'s time (s, from t0 on: the time
        held by ``hold`` does not count, paced time counts at its rate), or None before the
        plan."""
        memory = self.get_memory(context)
        return None if memory.trajectory is None else memory.trajectory_time(context.get_time())

    def get_duration(self, context: Context) -> float | None:
        """T (s) of the planned trajectory, or None."""
        trajectory = self.get_trajectory(context)
        return None if trajectory is None else trajectory.duration

    def get_plan_start_time(self, context: Context) -> float | None:
        """t0 (s): when the plan was made (or the direct reference switched on), or None."""
        return self.get_memory(context).plan_time

    def get_initial_features(self, context: Context) -> np.ndarray | None:
        """(4M,) the recorded initial image, or None."""
        initial = self.get_memory(context).initial
        return None if initial is None else initial.copy()

    def get_exploration_views(self, context: Context) -> np.ndarray:
        """(K, 2, M, 2) the exploration views recorded so far (K may be 0)."""
        views = self.get_memory(context).exploration_views
        if not views:
            return np.zeros((0, 2, self._num_points, 2))
        return np.stack(views)

    # ---- planning

    def plan(
        self,
        initial: np.ndarray,
        exploration_views: np.ndarray | tuple[np.ndarray, ...] = (),
        method: str | None = None,
    ) -> PlanResult:
        """Run the planner on an initial image (4M,) and exploration views (K, 2, M, 2), as
        this system does at plan time; ``method`` overrides the system's estimator (to
        compare estimators on the inputs of one run)."""
        m = self._num_points
        stereo = [np.asarray(v, dtype=np.float64).reshape(2, m, 2) for v in exploration_views]
        keep = []
        if self._exploration_as == "extra_poses":
            keep = _most_distinct(initial, stereo, self._max_extra_poses)
        extra = [stereo[i] for i in keep]
        for_f = [view for i, view in enumerate(stereo) if i not in keep]
        calibration = self._calibration
        if for_f:
            parts = ([] if calibration is None else [calibration]) + for_f
            calibration = np.concatenate(parts, axis=1)
        return plan_trajectory(
            np.asarray(initial, dtype=np.float64).reshape(2, m, 2),
            self._goal.reshape(2, m, 2),
            calibration=calibration,
            extra_poses=extra,
            views=self._views,
            knot_index=self._knot_index,
            method=self._method if method is None else method,
        )

    def _keep_view(self, s: np.ndarray, memory: PlannerMemory) -> bool:
        """Whether a complete sample s (4M,) differs enough from s_0 and the kept views."""
        assert memory.initial is not None
        others = [memory.initial, *(v.reshape(-1) for v in memory.exploration_views)]
        return all(np.max(np.abs(s - o)) > self._min_separation for o in others)

    def _update(self, context: Context, state: State) -> EventStatus:
        memory = self.get_memory(context)
        if memory.started:
            if memory.trajectory is None:
                return EventStatus.DidNothing()
            t = context.get_time()
            rate, pacing = self._rate(context, memory, t)
            if rate == memory.rate and pacing == memory.pacing:
                # DidNothing keeps the state (and the cached outputs) instead of re-storing
                # it, which would force s*(t) to be recomputed per reader.
                return EventStatus.DidNothing()
            memory = replace(memory, clock=memory.clock.with_rate(t, rate), pacing=pacing)
            state.get_mutable_abstract_state(self._memory_index).set_value(memory)
            return EventStatus.Succeeded()
        t = context.get_time()
        tolerance = _TIME_TOLERANCE * self._period
        planning = t >= self._plan_time - tolerance
        s = np.asarray(self._features_port.Eval(context), dtype=np.float64).copy()
        complete = bool(np.all(np.isfinite(s)))

        if self._reference == "direct":
            if planning:
                memory = replace(memory, started=True, plan_time=t)
        elif memory.initial is None:
            if complete:
                memory = replace(memory, initial=s)
        elif not planning and self._use_exploration and complete and self._keep_view(s, memory):
            view = s.reshape(2, self._num_points, 2)
            memory = replace(memory, exploration_views=(*memory.exploration_views, view))

        if self._reference == "planned" and planning:
            if memory.initial is None:
                if t >= self._plan_time + self._period + tolerance:
                    raise DrakeIbvsError(
                        f"ImageTrajectoryPlanner: no complete stereo image of the "
                        f"{self._num_points} gripper points by t = {t:.3f} s (plan_time = "
                        f"{self._plan_time:.3f} s); every point must be visible in both "
                        f"images at the start."
                    )
            else:
                memory = self._make_plan(memory, t)
        state.get_mutable_abstract_state(self._memory_index).set_value(memory)
        return EventStatus.Succeeded()

    def _rate(self, context: Context, memory: PlannerMemory, t: float) -> tuple[float, bool]:
        """(rate, pacing) from time t on: the reference's rate, 0 while held, else the pace's
        (or 1); and whether the pace goes on judging (a fault seen, not caught up with)."""
        if self._hold_port.HasValue(context) and self._hold_port.Eval(context)[0] > 0.5:
            return 0.0, memory.pacing
        trajectory, tau = memory.trajectory, memory.trajectory_time(t)
        if self._pace is None or tau >= trajectory.t_end:
            return 1.0, False
        stale = self._fresh_port.HasValue(context) and self._fresh_port.Eval(context)[0] < 0.5
        s = self._features_port.Eval(context)
        if stale:  # an old frame shows nothing new of the arm: keep the rate
            return max(memory.rate, self._pace.min_rate), True
        fault = not np.all(np.isfinite(s))
        if self._pace.when == "faults" and not (fault or memory.pacing):
            return 1.0, False
        shown = trajectory.value(memory.trajectory_time(t - self._period))
        rate = self._pace.rate(image_error_rms(s, shown))
        return rate, fault or rate < 1.0

    def _make_plan(self, memory: PlannerMemory, t: float) -> PlannerMemory:
        """Plan from ``memory`` at time t; returns the memory with the plan stored."""
        assert memory.initial is not None
        views = memory.exploration_views if self._use_exploration else ()
        try:
            plan = self.plan(memory.initial, views)
            trajectory = ImageTrajectory.from_plan(
                plan,
                memory.initial,
                self._goal,
                t0=t,
                duration=self._duration,
                peak_feature_speed=self._peak_speed,
                min_duration=self._min_duration,
                num_samples=self._num_samples,
            )
        except DrakeIbvsError as error:
            method = self._method if self._method is not None else "default"
            raise DrakeIbvsError(
                f"ImageTrajectoryPlanner: planning at t = {t:.3f} s failed (method {method}, "
                f"{len(views)} exploration views, "
                f"{0 if self._calibration is None else self._calibration.shape[1]} calibration "
                f"points): {error}"
            ) from error
        return replace(
            memory,
            started=True,
            plan_time=t,
            plan=plan,
            trajectory=trajectory,
            clock=ReferenceClock(t, t),
        )

    # ---- outputs

    def _trajectory_at(self, kind: str, trajectory: ImageTrajectory, t: float) -> np.ndarray:
        """trajectory.value(t) or .rate(t), memoised for the last (trajectory, t) of each kind:
        Drake re-evaluates the outputs once per reader in a period (the logger, then the
        controller), and the spline costs ~0.1 ms. The trajectory is immutable, so this is
        safe across contexts."""
        last = self._memo.get(kind)
        if last is not None and last[0] is trajectory and last[1] == t:
            return last[2]
        value = trajectory.value(t) if kind == "value" else trajectory.rate(t)
        self._memo[kind] = (trajectory, t, value)
        return value

    def _calc_reference(self, context: Context, output: BasicVector) -> None:
        memory = self.get_memory(context)
        if memory.trajectory is not None:
            t = memory.trajectory_time(context.get_time())
            output.SetFromVector(self._trajectory_at("value", memory.trajectory, t))
        elif self._reference == "direct" and memory.started:
            output.SetFromVector(self._goal)
        else:
            output.SetFromVector(np.full(self._num_features, np.nan))

    def _calc_plan_timing(self, context: Context, output: BasicVector) -> None:
        """[t0, duration] (s) of the planned trajectory, NaN before the plan (``direct``: the
        servo start and 0)."""
        memory = self.get_memory(context)
        start = np.nan if memory.plan_time is None else memory.plan_time
        if memory.trajectory is not None:
            duration = memory.trajectory.duration
        else:
            duration = 0.0 if memory.plan_time is not None else np.nan
        output.SetFromVector([start, duration])

    def _calc_reference_rate(self, context: Context, output: BasicVector) -> None:
        memory = self.get_memory(context)
        if memory.trajectory is not None and memory.rate == 0.0:
            output.SetFromVector(np.zeros(self._num_features))
        elif memory.trajectory is not None:
            t = memory.trajectory_time(context.get_time())
            rate = self._trajectory_at("rate", memory.trajectory, t)
            output.SetFromVector(rate if memory.rate == 1.0 else memory.rate * rate)
        elif self._reference == "direct" and memory.started:
            output.SetFromVector(np.zeros(self._num_features))
        else:
            output.SetFromVector(np.full(self._num_features, np.nan))
