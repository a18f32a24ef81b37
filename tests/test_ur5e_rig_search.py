"""The ray-casting occlusion model of benchmarks/ur5e_rig_search.py against the gripper's
geometry (models/gripper.sdf)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from drake_ibvs.station.robot import LED_POSITIONS_GRIPPER

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def occlusion():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        from ur5e_rig_search import GripperOcclusion
    finally:
        sys.path.remove(str(BENCHMARKS))
    return GripperOcclusion()


def _camera(degrees: float, towards: tuple[float, float]) -> np.ndarray:
    """A camera 1 m from the LEDs' centre, ``degrees`` off the approach axis (gripper z)
    towards the gripper-frame direction (x, y)."""
    angle = np.radians(degrees)
    direction = np.array([np.sin(angle) * towards[0], np.sin(angle) * towards[1], np.cos(angle)])
    return LED_POSITIONS_GRIPPER.mean(axis=0) + direction


def test_reads_the_palm_fingers_and_posts_from_the_sdf(occlusion):
    # tool adapter + palm + two fingers; three posts of radius 2.5 mm
    assert len(occlusion.box_centres) == 4
    np.testing.assert_allclose(occlusion.box_halves[1], [0.0425, 0.0175, 0.0125])
    assert len(occlusion.post_radii) % 3 == 0
    np.testing.assert_allclose(occlusion.post_radii, 0.0025)


def test_every_led_is_whole_seen_along_the_approach_axis(occlusion):
    np.testing.assert_array_equal(occlusion.visible_fraction(_camera(0.0, (1.0, 0.0))), 1.0)
    np.testing.assert_array_equal(occlusion.visible_fraction(_camera(40.0, (1.0, 0.0))), 1.0)


@pytest.mark.parametrize(("side", "led"), [(-1.0, 4), (1.0, 3)])
def test_the_palm_cuts_the_low_led_on_the_far_side(occlusion, side, led):
    # led4 (led3) sits on the palm's +y (-y) side below its top face: a camera 40 deg towards
    # -y (+y) sees the palm cut off part of it, and every other LED whole.
    visible = occlusion.visible_fraction(_camera(40.0, (0.0, side)))
    assert visible[led] < 0.8
    np.testing.assert_array_equal(np.delete(visible, led), 1.0)
