"""The simulated work cell: an arm with the LED gripper, its joint servo, two fixed cameras and
the feature source, built as one Drake diagram (:func:`make_station`).

Everything here is ground truth. The visual servo (:mod:`drake_ibvs.diagram.visual_servo`)
sees only what the station exports: pixels, visibility and joint readings.
"""

from drake_ibvs.station.arms import ARMS, Arm
from drake_ibvs.station.station import Station, make_station

__all__ = ["ARMS", "Arm", "Station", "make_station"]
