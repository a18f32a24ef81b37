"""Tests for drake_ibvs.faults: the fault configs and their effect on one frame."""

# (No `from __future__ import annotations`: yaml_load_typed reads _Holder's field types.)

from dataclasses import dataclass, field

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.faults import FaultConfig, apply_faults, plan_faults

M = 5
PERIOD = 0.1


@dataclass
class _Holder:
    faults: list[FaultConfig] = field(default_factory=list)


def _frame(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(0, 300, 4 * M), np.ones(2 * M)


def test_faults_load_from_yaml() -> None:
    text = """
faults:
  - {kind: dropout, start_fraction: 0.4, count: 2}
  - {kind: dropout, start: 5.0, duration: 0.5, leds: [0, 3], cameras: left}
  - {kind: noise_burst, start: 6.0, duration: 0.5, amplitude_px: 10.0}
  - {kind: outlier, start: 7.0, duration: 0.5, leds: [2], offset_px: 40.0}
  - {kind: frame_drop, start: 8.0, duration: 0.3}
  - {kind: estimator_reset, start: 9.0}
"""
    faults = yaml_load_typed(schema=_Holder, data=text).faults
    assert [f.kind for f in faults] == [
        "dropout",
        "dropout",
        "noise_burst",
        "outlier",
        "frame_drop",
        "estimator_reset",
    ]
    assert faults[0].start is None and faults[0].start_fraction == 0.4
    assert faults[0].duration == 1.0 and faults[0].cameras == "both"  # the defaults
    assert faults[1].leds == [0, 3] and faults[1].cameras == "left"
    for fault in faults:
        fault.validate(M)
    with pytest.raises(RuntimeError):
        yaml_load_typed(schema=_Holder, data="faults: [{kind: dropout, strat: 1.0}]")


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        (FaultConfig(kind="smoke"), "kind"),
        (FaultConfig(start=-1.0), "start"),
        (FaultConfig(start=1.0, start_fraction=0.5), "not both"),
        (FaultConfig(start_fraction=1.5), "start_fraction"),
        (FaultConfig(start=1.0, duration=0.0), "duration"),
        (FaultConfig(start=1.0, cameras="middle"), "cameras"),
        (FaultConfig(start=1.0, leds=[1, 1]), "distinct"),
        (FaultConfig(start=1.0, leds=[7]), "beyond"),
        (FaultConfig(start=1.0, count=6), "count"),
        (FaultConfig(kind="outlier", start=1.0, leds=[0, 1]), "one LED"),
        (FaultConfig(kind="noise_burst", start=1.0, amplitude_px=0.0), "amplitude_px"),
        (FaultConfig(kind="outlier", start=1.0, offset_px=-3.0), "offset_px"),
    ],
)
def test_bad_faults_raise(fault: FaultConfig, message: str) -> None:
    with pytest.raises(DrakeIbvsError, match=message):
        fault.validate(M)


def test_start_fraction_resolves_to_seconds() -> None:
    fault = FaultConfig(start_fraction=0.25)
    with pytest.raises(DrakeIbvsError, match="resolve"):
        plan_faults([fault], M)
    assert fault.resolved(2.0, 8.0).start == pytest.approx(4.0)
    assert FaultConfig().resolved(2.0, 10.0).start == pytest.approx(6.0)  # 40 % by default
    assert FaultConfig(start=3.0).resolved(2.0, 10.0).start == 3.0
    with pytest.raises(DrakeIbvsError, match="finite"):
        fault.resolved(np.nan, 8.0)


def test_no_fault_active_returns_the_frame() -> None:
    rng = np.random.default_rng(0)
    s, vis = _frame(rng)
    plans = plan_faults([FaultConfig(start=1.0)], M)
    for k in (0, 9, 20, 100):
        effect = apply_faults(plans, k, PERIOD, s, vis, s * 0, vis * 0)
        np.testing.assert_array_equal(effect.features, s)
        np.testing.assert_array_equal(effect.visibility, vis)
        assert effect.fresh and not effect.reset


def test_dropout_hides_the_chosen_leds_in_the_chosen_cameras() -> None:
    rng = np.random.default_rng(1)
    s, vis = _frame(rng)
    plans = plan_faults([FaultConfig(start=1.0, duration=0.5, leds=[1, 4], cameras="right")], M)
    for k, active in ((9, False), (10, True), (14, True), (15, False)):
        effect = apply_faults(plans, k, PERIOD, s, vis, s, vis)
        hidden = np.zeros(2 * M, bool)
        if active:
            hidden[[M + 1, M + 4]] = True
        np.testing.assert_array_equal(effect.visibility, np.where(hidden, 0.0, 1.0))
        uv = effect.features.reshape(-1, 2)
        assert np.all(np.isnan(uv[hidden])) and np.all(np.isfinite(uv[~hidden]))
    random_pick = plan_faults([FaultConfig(start=0.0, count=3)], M, seed=4)[0]
    again = plan_faults([FaultConfig(start=0.0, count=3)], M, seed=4)[0]
    np.testing.assert_array_equal(random_pick.points, again.points)  # deterministic
    leds = random_pick.points[:3]
    assert len(set(leds.tolist())) == 3
    np.testing.assert_array_equal(random_pick.points[3:], leds + M)  # same LEDs, both cameras


def test_noise_burst_is_bounded_and_deterministic() -> None:
    rng = np.random.default_rng(2)
    s, vis = _frame(rng)
    s[4:6] = np.nan  # one point unseen stays unseen
    plans = plan_faults([FaultConfig(kind="noise_burst", start=0.0, amplitude_px=10.0)], M, 3)
    a = apply_faults(plans, 3, PERIOD, s, vis, s, vis, seed=3).features
    b = apply_faults(plans, 3, PERIOD, s, vis, s, vis, seed=3).features
    c = apply_faults(plans, 4, PERIOD, s, vis, s, vis, seed=3).features
    np.testing.assert_array_equal(a, b)
    seen = np.isfinite(s)
    assert np.all(np.isnan(a[~seen]))
    assert np.max(np.abs(a[seen] - s[seen])) <= 10.0
    assert np.max(np.abs(a[seen] - s[seen])) > 5.0
    assert not np.allclose(a[seen], c[seen])


def test_outlier_moves_one_led_by_the_offset_and_keeps_it_visible() -> None:
    rng = np.random.default_rng(3)
    s, vis = _frame(rng)
    plans = plan_faults([FaultConfig(kind="outlier", start=0.0, leds=[2], offset_px=40.0)], M)
    effect = apply_faults(plans, 0, PERIOD, s, vis, s, vis)
    moved = np.linalg.norm((effect.features - s).reshape(-1, 2), axis=1)
    np.testing.assert_allclose(moved[[2, M + 2]], 40.0)
    assert np.all(moved[[p for p in range(2 * M) if p not in (2, M + 2)]] == 0.0)
    np.testing.assert_array_equal(effect.visibility, vis)


def test_frame_drop_holds_the_last_fresh_frame_and_marks_it_stale() -> None:
    rng = np.random.default_rng(4)
    s, vis = _frame(rng)
    held_s, held_vis = _frame(rng)
    plans = plan_faults([FaultConfig(kind="frame_drop", start=0.5, duration=0.3)], M)
    for k in (5, 6, 7):
        effect = apply_faults(plans, k, PERIOD, s, vis, held_s, held_vis)
        assert not effect.fresh
        np.testing.assert_array_equal(effect.features, held_s)
    assert apply_faults(plans, 8, PERIOD, s, vis, held_s, held_vis).fresh


def test_estimator_reset_flags_one_frame() -> None:
    rng = np.random.default_rng(5)
    s, vis = _frame(rng)
    plans = plan_faults([FaultConfig(kind="estimator_reset", start=0.95)], M)
    flags = [apply_faults(plans, k, PERIOD, s, vis, s, vis).reset for k in range(20)]
    assert flags.count(True) == 1 and flags[10]
