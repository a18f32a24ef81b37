"""Sensor and estimator faults as scenario data, and their effect on one stereo measurement.

A fault is a :class:`FaultConfig` (loaded from a scenario's YAML with
:func:`pydrake.common.yaml.yaml_load_typed`); ``kind`` says what goes wrong::

    faults:
      - {kind: dropout, start_fraction: 0.4, duration: 1.0, count: 2, cameras: both}
      - {kind: dropout, start: 5.0, duration: 1.0, leds: [0, 3], cameras: left}
      - {kind: noise_burst, start: 6.0, duration: 0.5, amplitude_px: 10.0}
      - {kind: outlier, start: 7.0, duration: 0.5, leds: [2], offset_px: 40.0}
      - {kind: frame_drop, start: 8.0, duration: 0.3}
      - {kind: estimator_reset, start: 9.0}

The kinds:

* ``dropout``: the LEDs ``leds`` (or ``count`` LEDs drawn from the seed) are not seen: their
  features are NaN and their visibility 0;
* ``noise_burst``: U[-amplitude_px, amplitude_px] is added to every seen coordinate, on top of
  the source's own noise;
* ``outlier``: one LED (``leds[0]``, or one drawn from the seed) is measured ``offset_px`` away
  from where it is, in a direction drawn from the seed, and still reported as seen (a
  reflection taken for the LED);
* ``frame_drop``: no new image: the features and visibility hold their last fresh value and
  the frame is marked stale;
* ``estimator_reset``: the Jacobian estimate is thrown away at ``start`` (a one-sample flag).

Times refer to the camera sample: a fault on [start, start + duration) changes the frames
sampled in that window. ``start`` (s) or ``start_fraction`` (of the planned trajectory, from its
start to its end) gives the start; :meth:`FaultConfig.resolved` turns a fraction into seconds
once the plan's timing is known (or ``FaultInjector`` places it at run time from its
``plan_timing`` input); with neither, a fault starts at 40 % of the plan.

Feature layout (M LEDs): s = [u_L1, v_L1, ..., u_LM, v_LM, u_R1, v_R1, ...] (4M pixels) and
visibility = [left 1..M, right 1..M] (2M); point p in 0..2M-1 has coordinates s[2p : 2p + 2].

Randomness is deterministic: the LEDs and directions a fault picks come from
``numpy.random.default_rng([seed, fault index])`` and the burst noise of frame k from
``default_rng([seed, fault index, k])``, so the effect on a frame depends on its index only.

(No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the dataclass field
types at run time.)
"""

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from drake_ibvs.errors import DrakeIbvsError

__all__ = [
    "CAMERAS",
    "DEFAULT_START_FRACTION",
    "FAULT_KINDS",
    "FaultConfig",
    "FaultPlan",
    "FrameEffect",
    "apply_faults",
    "plan_faults",
]

FAULT_KINDS = ("dropout", "noise_burst", "outlier", "frame_drop", "estimator_reset")
CAMERAS = ("left", "right", "both")
#: Where along the plan a fault with neither ``start`` nor ``start_fraction`` begins.
DEFAULT_START_FRACTION = 0.4
# Relative tolerance (of the period) on frame times against a fault's window.
_TIME_TOLERANCE = 1e-6


@dataclass
class FaultConfig:
    """One fault (module docstring).

    Attributes:
        kind: one of ``FAULT_KINDS``.
        start: start time of the fault (s), or None to use ``start_fraction``.
        start_fraction: start as a fraction in [0, 1] of the planned trajectory (0 = its
            start, 1 = its end), or None; resolved with :meth:`resolved`.
        duration: how long it lasts (s, > 0; ignored by ``estimator_reset``).
        cameras: "left", "right" or "both".
        leds: the LEDs it hits (0-based); empty = drawn from the seed (``count`` of them for
            ``dropout``, one for ``outlier``; ignored by the other kinds).
        count: ``dropout``: how many LEDs to hide when ``leds`` is empty.
        amplitude_px: ``noise_burst``: bound A of the added uniform noise (pixels, > 0).
        offset_px: ``outlier``: how far the measurement jumps (pixels, > 0).
    """

    kind: str = "dropout"
    start: float | None = None
    start_fraction: float | None = None
    duration: float = 1.0
    cameras: str = "both"
    leds: list[int] = field(default_factory=list)
    count: int = 2
    amplitude_px: float = 10.0
    offset_px: float = 40.0

    def validate(self, num_points: int | None = None) -> "FaultConfig":
        """Check the values (and the LED indices against M = ``num_points`` when given);
        raise :class:`DrakeIbvsError` naming the bad field. Returns self."""
        where = f"fault {self.kind!r}"
        if self.kind not in FAULT_KINDS:
            raise DrakeIbvsError(f"fault kind must be one of {FAULT_KINDS}, got {self.kind!r}.")
        if self.start is not None and not (math.isfinite(self.start) and self.start >= 0.0):
            raise DrakeIbvsError(f"{where}: start must be a time >= 0 (s), got {self.start}.")
        if self.start_fraction is not None:
            if self.start is not None:
                raise DrakeIbvsError(f"{where}: give start or start_fraction, not both.")
            if not 0.0 <= self.start_fraction <= 1.0:
                raise DrakeIbvsError(
                    f"{where}: start_fraction must be in [0, 1] (of the planned trajectory), "
                    f"got {self.start_fraction}."
                )
        if self.kind != "estimator_reset" and not (
            math.isfinite(self.duration) and self.duration > 0.0
        ):
            raise DrakeIbvsError(f"{where}: duration must be > 0 (s), got {self.duration}.")
        if self.cameras not in CAMERAS:
            raise DrakeIbvsError(
                f"{where}: cameras must be one of {CAMERAS}, got {self.cameras!r}."
            )
        if len(set(self.leds)) != len(self.leds) or any(i < 0 for i in self.leds):
            raise DrakeIbvsError(
                f"{where}: leds must be distinct LED indices >= 0, got {self.leds}."
            )
        if num_points is not None and any(i >= num_points for i in self.leds):
            raise DrakeIbvsError(
                f"{where}: leds {self.leds} name an LED beyond the {num_points} of the gripper "
                f"(0-based: 0..{num_points - 1})."
            )
        if self.kind == "dropout" and not self.leds:
            if self.count < 1 or (num_points is not None and self.count > num_points):
                limit = "" if num_points is None else f" and <= {num_points}"
                raise DrakeIbvsError(
                    f"{where}: count must be >= 1{limit} (LEDs to hide), got {self.count}."
                )
        if self.kind == "outlier" and len(self.leds) > 1:
            raise DrakeIbvsError(f"{where}: an outlier hits one LED, got leds {self.leds}.")
        if self.kind == "noise_burst" and not (
            math.isfinite(self.amplitude_px) and self.amplitude_px > 0.0
        ):
            raise DrakeIbvsError(
                f"{where}: amplitude_px must be > 0 (pixels), got {self.amplitude_px}."
            )
        if self.kind == "outlier" and not (math.isfinite(self.offset_px) and self.offset_px > 0):
            raise DrakeIbvsError(f"{where}: offset_px must be > 0 (pixels), got {self.offset_px}.")
        return self

    @property
    def needs_plan_timing(self) -> bool:
        """True while the start is a fraction of the plan (not yet seconds)."""
        return self.start is None

    def resolved(self, plan_start_s: float, plan_duration_s: float) -> "FaultConfig":
        """A copy with ``start`` in seconds: plan_start + fraction * plan_duration (the
        fraction defaults to ``DEFAULT_START_FRACTION``); unchanged if ``start`` is given."""
        if self.start is not None:
            return dataclasses.replace(self)
        if not (math.isfinite(plan_start_s) and math.isfinite(plan_duration_s)):
            raise DrakeIbvsError(
                f"fault {self.kind!r}: the plan timing must be finite to place start_fraction, "
                f"got start {plan_start_s} s and duration {plan_duration_s} s."
            )
        if plan_duration_s < 0.0:
            raise DrakeIbvsError(
                f"fault {self.kind!r}: the plan duration must be >= 0 (s), got {plan_duration_s}."
            )
        fraction = DEFAULT_START_FRACTION if self.start_fraction is None else self.start_fraction
        start = plan_start_s + fraction * plan_duration_s
        return dataclasses.replace(self, start=float(start), start_fraction=None)


@dataclass(frozen=True)
class FaultPlan:
    """A validated fault with its seed-drawn choices fixed (:func:`plan_faults`).

    Attributes:
        config: the fault, ``start`` in seconds.
        index: its position in the fault list (seeds its per-frame noise).
        points: (K,) the hit points p in 0..2M-1 (LEDs in the chosen cameras).
        offset: (2,) the outlier's jump (pixels); zeros for the other kinds.
    """

    config: FaultConfig
    index: int
    points: np.ndarray
    offset: np.ndarray

    def start_time(self, plan_timing: tuple[float, float] | None = None) -> float | None:
        """The start (s): ``config.start``, or its fraction of the plan placed with
        ``plan_timing`` = (plan start s, plan duration s); None while that is unknown (None or
        NaN)."""
        if self.config.start is not None:
            return self.config.start
        if plan_timing is None or not all(math.isfinite(x) for x in plan_timing):
            return None
        return self.config.resolved(*plan_timing).start

    def active(
        self, frame_time: float, period: float, plan_timing: tuple[float, float] | None = None
    ) -> bool:
        """Whether the frame sampled at ``frame_time`` (s) falls in the fault's window
        (``estimator_reset``: the one frame at or after its start); a fault placed on the plan
        is inactive while ``plan_timing`` is unknown."""
        start = self.start_time(plan_timing)
        if start is None:
            return False
        tolerance = _TIME_TOLERANCE * period
        duration = period if self.config.kind == "estimator_reset" else self.config.duration
        return start - tolerance <= frame_time < start + duration - tolerance


def plan_faults(
    faults: Sequence[FaultConfig],
    num_points: int,
    seed: int = 0,
    allow_plan_fractions: bool = False,
) -> tuple[FaultPlan, ...]:
    """Validate ``faults`` for M = ``num_points`` LEDs and draw their random choices.

    Args:
        faults: the faults.
        num_points: M.
        seed: seeds the random choices.
        allow_plan_fractions: accept faults placed on the plan (``start`` None), to be placed
            at run time (:meth:`FaultPlan.active` with the plan timing).

    Raises:
        DrakeIbvsError: a bad fault, or, without ``allow_plan_fractions``, one whose start is
            still a fraction of the plan (call :meth:`FaultConfig.resolved` first).
    """
    if int(num_points) != num_points or num_points < 1:
        raise DrakeIbvsError(f"num_points must be a positive integer, got {num_points}.")
    if int(seed) != seed or seed < 0:
        raise DrakeIbvsError(f"the fault seed must be a non-negative integer, got {seed}.")
    m = int(num_points)
    plans = []
    for index, fault in enumerate(faults):
        if not isinstance(fault, FaultConfig):
            raise DrakeIbvsError(f"faults[{index}] must be a FaultConfig, got {type(fault)}.")
        fault.validate(m)
        if fault.needs_plan_timing and not allow_plan_fractions:
            raise DrakeIbvsError(
                f"faults[{index}] ({fault.kind}) starts at a fraction of the plan; resolve it to "
                "seconds with FaultConfig.resolved(plan_start_s, plan_duration_s) first."
            )
        rng = np.random.default_rng([int(seed), index])
        leds = np.asarray(fault.leds, dtype=int)
        if fault.kind == "dropout" and leds.size == 0:
            leds = np.sort(rng.choice(m, size=fault.count, replace=False))
        elif fault.kind == "outlier" and leds.size == 0:
            leds = np.array([int(rng.integers(m))])
        elif fault.kind not in ("dropout", "outlier"):
            leds = np.arange(m)
        offset = np.zeros(2)
        if fault.kind == "outlier":
            angle = rng.uniform(0.0, 2.0 * math.pi)
            offset = fault.offset_px * np.array([math.cos(angle), math.sin(angle)])
        cameras = {"left": [0], "right": [1], "both": [0, 1]}[fault.cameras]
        points = np.concatenate([leds + c * m for c in cameras]).astype(int)
        plans.append(FaultPlan(dataclasses.replace(fault), index, points, offset))
    return tuple(plans)


@dataclass(frozen=True)
class FrameEffect:
    """One frame after the faults.

    Attributes:
        features: (4M,) pixels, NaN where not seen.
        visibility: (2M,) 1.0 / 0.0.
        fresh: False when the frame is a held copy of the last fresh one (``frame_drop``).
        reset: True on the frame at which the Jacobian estimate is thrown away.
    """

    features: np.ndarray
    visibility: np.ndarray
    fresh: bool
    reset: bool


def apply_faults(
    plans: Sequence[FaultPlan],
    frame_index: int,
    period: float,
    features: np.ndarray,
    visibility: np.ndarray,
    held_features: np.ndarray,
    held_visibility: np.ndarray,
    seed: int = 0,
    plan_timing: tuple[float, float] | None = None,
) -> FrameEffect:
    """The faults' effect on the frame sampled at ``frame_index * period``.

    Args:
        plans: from :func:`plan_faults`.
        frame_index: k >= 0, the frame's sample index.
        period: the camera period (s).
        features: (4M,) the source's measurement (pixels, NaN where not seen).
        visibility: (2M,) the source's visibility.
        held_features, held_visibility: the last fresh frame after the faults (returned for a
            dropped frame).
        seed: the seed of :func:`plan_faults`.
        plan_timing: (plan start s, plan duration s) for faults placed on the plan, or None.

    Returns:
        The frame; with no fault active, the inputs themselves (as float arrays).
    """
    s = np.asarray(features, dtype=float)
    visible = np.asarray(visibility, dtype=float)
    t = frame_index * period
    active = [plan for plan in plans if plan.active(t, period, plan_timing)]
    if not active:
        return FrameEffect(s, visible, True, False)
    s = s.copy()
    visible = visible.copy()
    reset = False
    for plan in active:
        kind = plan.config.kind
        uv = s.reshape(-1, 2)  # (2M, 2) view
        if kind == "noise_burst":
            rng = np.random.default_rng([int(seed), plan.index, int(frame_index)])
            a = plan.config.amplitude_px
            uv += rng.uniform(-a, a, size=uv.shape)  # NaN stays NaN
        elif kind == "outlier":
            uv[plan.points] += plan.offset
        elif kind == "dropout":
            uv[plan.points] = np.nan
            visible[plan.points] = 0.0
        elif kind == "estimator_reset":
            reset = True
    if any(plan.config.kind == "frame_drop" for plan in active):
        return FrameEffect(
            np.array(held_features, dtype=float),
            np.array(held_visibility, dtype=float),
            False,
            reset,
        )
    return FrameEffect(s, visible, True, reset)
