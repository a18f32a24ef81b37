"""How fast the reference s*(t) advances along its trajectory (pure Python / numpy).

The planner's reference is s*(t) = S(tau(t)), with S the time-parameterised trajectory
(:class:`drake_ibvs.control.timing.ImageTrajectory`) and tau the *trajectory time*. tau runs
at a rate r in [0, 1] per second of simulated time:

* r = 1 normally: s*(t) is the plan as timed;
* r = 0 while the controller re-explores or waits for its features (the planner's ``hold``);
* with a :class:`TrackingPace`, r < 1 while the arm falls behind s*(t). The reference waits
  for an arm that cannot keep up (a Jacobian estimate gone wrong, LEDs hidden, frames lost)
  instead of running away from it: a tracking error that grows mid-path carries the unseen
  LEDs with it, out of the image.

tau is piecewise linear in t: a :class:`ReferenceClock` holds the last change of rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["PACE_WHEN", "ReferenceClock", "TrackingPace"]

#: When a :class:`TrackingPace` applies: only while a fault is seen (a point missing in either
#: image, or a stale frame), or always.
PACE_WHEN = ("faults", "always")


@dataclass(frozen=True)
class ReferenceClock:
    """tau(t) = anchor_value + rate (t - anchor_time), from the last change of rate on.

    Attributes:
        anchor_time: simulation time of the last change of rate (s).
        anchor_value: the trajectory time tau then (s).
        rate: d tau / dt since then, in [0, 1].
    """

    anchor_time: float
    anchor_value: float
    rate: float = 1.0

    def at(self, t: float) -> float:
        """tau(t) (s), for t at or after ``anchor_time``."""
        return self.anchor_value + self.rate * (t - self.anchor_time)

    def with_rate(self, t: float, rate: float) -> ReferenceClock:
        """The clock that runs at ``rate`` from time t on (itself when the rate is the same)."""
        if rate == self.rate:
            return self
        return ReferenceClock(float(t), self.at(t), float(rate))


@dataclass(frozen=True)
class TrackingPace:
    """The reference's rate from the tracking error e (RMS px over the points seen).

    r(e) = 1 up to ``start_px``, then falls linearly to ``min_rate`` at ``stop_px`` and stays
    there beyond. ``min_rate`` > 0 keeps the reference creeping on where the error cannot
    shrink while it waits (an arm whose estimated Jacobian is wrong), so that re-exploration's
    own, larger threshold can still be reached.

    Attributes:
        start_px: e at which the reference starts to slow (px, > 0).
        stop_px: e at which it reaches ``min_rate`` (px, > ``start_px``).
        min_rate: the slowest rate, in [0, 1).
        when: "faults" (only while a point is missing or the frame is stale) or "always".
    """

    start_px: float
    stop_px: float
    min_rate: float = 0.0
    when: str = "faults"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_px) and self.start_px > 0.0):
            raise DrakeIbvsError(f"the pace's start_px must be > 0, got {self.start_px}.")
        if not (math.isfinite(self.stop_px) and self.stop_px > self.start_px):
            raise DrakeIbvsError(
                f"the pace's stop_px must be > start_px ({self.start_px}), got {self.stop_px}."
            )
        if not (math.isfinite(self.min_rate) and 0.0 <= self.min_rate < 1.0):
            raise DrakeIbvsError(f"the pace's min_rate must lie in [0, 1), got {self.min_rate}.")
        if self.when not in PACE_WHEN:
            raise DrakeIbvsError(f"the pace's when must be one of {PACE_WHEN}, got {self.when!r}.")

    def rate(self, error_px: float) -> float:
        """r(e) in [min_rate, 1]; 1 for a NaN error (nothing seen to judge by)."""
        if not error_px > self.start_px:  # also NaN
            return 1.0
        fraction = min((error_px - self.start_px) / (self.stop_px - self.start_px), 1.0)
        return 1.0 - fraction * (1.0 - self.min_rate)
