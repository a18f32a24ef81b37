"""Tests for drake_ibvs.vision.blobs on synthetic images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.vision.blobs import (
    BLOB_AMBIGUOUS,
    BLOB_MISSING,
    BLOB_OK,
    BLOB_PARTIAL,
    BLOB_SMALL,
    BLOB_SPLIT,
    BlobRules,
    detect_colored_blobs,
    find_blob_candidates,
    reference_hues,
    select_led_blobs,
)

LED_COLORS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]
)
SHIFT = 4  # cv2 sub-pixel drawing: coordinates in 1/16 px


def _fixed(x: float) -> int:
    return int(round(x * (1 << SHIFT)))


def _shaded_disc(img: np.ndarray, center: np.ndarray, radius: float, rgb: np.ndarray) -> None:
    """A Lambert-like shaded sphere image: concentric anti-aliased cv2 circles, dark rim to
    bright centre, plus a desaturated specular highlight off-centre."""
    c = (_fixed(center[0]), _fixed(center[1]))
    n_rings = 12
    for i in range(n_rings):
        r = radius * (1.0 - i / n_rings)
        shade = 0.3 + 0.7 * np.sqrt(1.0 - (r / radius) ** 2 * 0.99)
        color = tuple(float(x) for x in 255.0 * shade * rgb)
        cv2.circle(img, c, _fixed(r), color, thickness=-1, lineType=cv2.LINE_AA, shift=SHIFT)
    hl = (_fixed(center[0] - 0.3 * radius), _fixed(center[1] - 0.3 * radius))
    cv2.circle(img, hl, _fixed(0.2 * radius), (250, 250, 250), -1, cv2.LINE_AA, SHIFT)


def _cluttered_background(rng: np.random.Generator, h: int = 240, w: int = 320) -> np.ndarray:
    img = np.full((h, w, 3), 128, dtype=np.uint8)
    for _ in range(40):  # low-saturation clutter (saturation < 0.3), like the work cell
        base = rng.uniform(40, 230)
        tint = rng.uniform(0.75, 1.0, size=3)
        color = tuple(float(x) for x in base * tint / tint.max())
        p0 = rng.integers(0, [w, h])
        p1 = p0 + rng.integers(5, 60, size=2)
        if rng.random() < 0.5:
            cv2.rectangle(img, tuple(int(x) for x in p0), tuple(int(x) for x in p1), color, -1)
        else:
            cv2.line(img, tuple(int(x) for x in p0), tuple(int(x) for x in p1), color, 3)
    img += rng.integers(0, 4, size=img.shape, dtype=np.uint8)  # sensor noise, grey
    return img


def test_reference_hues() -> None:
    np.testing.assert_allclose(reference_hues(LED_COLORS), [0, 120, 240, 60, 300], atol=1e-3)
    with pytest.raises(DrakeIbvsError):
        reference_hues([[0.5, 0.5, 0.5]])
    with pytest.raises(DrakeIbvsError):
        detect_colored_blobs(np.zeros((10, 10, 3), np.uint8), [[1, 0, 0], [1, 0.01, 0]])
    with pytest.raises(DrakeIbvsError):
        detect_colored_blobs(np.zeros((10, 10), np.uint8), LED_COLORS)


def test_shaded_discs_on_clutter_subpixel() -> None:
    rng = np.random.default_rng(0)
    worst = 0.0
    for _trial in range(5):
        img = _cluttered_background(rng)
        centers = np.c_[rng.uniform(30, 290, 5), rng.uniform(30, 210, 5)]
        # keep discs apart so they do not overlap
        while (
            np.min(np.linalg.norm(centers[:, None] - centers[None], axis=2) + 1e3 * np.eye(5)) < 30
        ):
            centers = np.c_[rng.uniform(30, 290, 5), rng.uniform(30, 210, 5)]
        radii = rng.uniform(4.0, 10.0, 5)
        for c, r, col in zip(centers, radii, LED_COLORS, strict=True):
            _shaded_disc(img, c, r, col)
        centers_q = np.round(centers * (1 << SHIFT)) / (1 << SHIFT)
        uv, found = detect_colored_blobs(img, LED_COLORS)
        assert found.all()
        err = np.linalg.norm(uv - centers_q, axis=1)
        worst = max(worst, err.max())
    assert worst < 0.3, worst


def test_image_with_alpha_and_largest_component_wins() -> None:
    img = np.full((120, 160, 3), 100, dtype=np.uint8)
    _shaded_disc(img, np.array([40.25, 60.5]), 9.0, LED_COLORS[0])
    _shaded_disc(img, np.array([120.0, 30.0]), 3.0, LED_COLORS[0])  # smaller red distractor
    rgba = np.concatenate([img, np.full((120, 160, 1), 255, np.uint8)], axis=2)
    uv, found = detect_colored_blobs(rgba, LED_COLORS[:1])
    assert found[0]
    np.testing.assert_allclose(uv[0], [40.25, 60.5], atol=0.3)


def test_missing_colour_is_nan() -> None:
    img = _cluttered_background(np.random.default_rng(5))
    _shaded_disc(img, np.array([50.0, 50.0]), 8.0, LED_COLORS[0])
    _shaded_disc(img, np.array([150.0, 100.0]), 8.0, LED_COLORS[2])
    _shaded_disc(img, np.array([250.0, 60.0]), 0.6, LED_COLORS[4])  # < min_area
    uv, found = detect_colored_blobs(img, LED_COLORS, min_area=10)
    np.testing.assert_array_equal(found, [True, False, True, False, False])
    assert np.all(np.isnan(uv[~found])) and np.all(np.isfinite(uv[found]))


def test_hole_filling_removes_highlight_bias() -> None:
    img = np.full((100, 100, 3), 128, dtype=np.uint8)
    _shaded_disc(img, np.array([50.0, 50.0]), 15.0, LED_COLORS[1])
    filled, _ = detect_colored_blobs(img, LED_COLORS[1:2])
    holed, _ = detect_colored_blobs(img, LED_COLORS[1:2], fill_holes=False)
    assert np.linalg.norm(filled[0] - 50.0) < 0.2
    assert np.linalg.norm(holed[0] - 50.0) > np.linalg.norm(filled[0] - 50.0)


def _scene(centres: np.ndarray, radius: float = 6.0, size=(160, 200)) -> np.ndarray:
    img = np.full((*size, 3), 110, dtype=np.uint8)
    for c, col in zip(centres, LED_COLORS[: len(centres)], strict=True):
        _shaded_disc(img, c, radius, col)
    return img


CENTRES = np.array([[30.0, 40.0], [80.0, 40.0], [130.0, 40.0], [55.0, 110.0], [105.0, 110.0]])


def _judge(img: np.ndarray, **kwargs) -> list:
    return select_led_blobs(find_blob_candidates(img, LED_COLORS), BlobRules(), **kwargs)


def test_whole_leds_are_accepted_with_the_plain_centroids() -> None:
    img = _scene(CENTRES)
    choices = _judge(img)
    assert [c.status for c in choices] == [BLOB_OK] * 5
    uv, _ = detect_colored_blobs(img, LED_COLORS)
    np.testing.assert_array_equal(np.array([c.blobs[0].centroid for c in choices]), uv)
    assert all(0.75 < c.blobs[0].fill < 0.95 for c in choices)


def test_an_led_split_by_a_link_is_not_seen() -> None:
    img = _scene(CENTRES)
    cv2.rectangle(img, (77, 20), (80, 60), (90, 90, 90), -1)  # a thin link across LED 1
    uv, found = detect_colored_blobs(img, LED_COLORS)
    assert found[1] and np.linalg.norm(uv[1] - CENTRES[1]) > 1.0  # the old rule: biased
    choices = _judge(img)
    assert choices[1].status == BLOB_SPLIT
    assert [c.status for i, c in enumerate(choices) if i != 1] == [BLOB_OK] * 4


def test_an_led_partly_hidden_is_not_seen() -> None:
    img = _scene(CENTRES)
    cv2.rectangle(img, (132, 20), (150, 60), (90, 90, 90), -1)  # hides 40 % of LED 2
    uv, found = detect_colored_blobs(img, LED_COLORS)
    assert found[2] and np.linalg.norm(uv[2] - CENTRES[2]) > 1.0
    assert _judge(img)[2].status == BLOB_PARTIAL


def test_an_led_much_smaller_than_expected_is_not_seen() -> None:
    img = _scene(CENTRES[:4])
    _shaded_disc(img, CENTRES[4], 2.5, LED_COLORS[4])  # round, but a sixth of the others
    choices = _judge(img)
    assert choices[4].status == BLOB_SMALL
    # Against its own recent area: a round blob at half its recent area (a round hole
    # in front of it) is not trusted either.
    img = _scene(CENTRES)
    area = find_blob_candidates(img, LED_COLORS)[0][0].area
    recent = np.full(5, np.nan)
    recent[0] = 2.5 * area
    assert _judge(img, recent_area=recent)[0].status == BLOB_SMALL
    recent[0] = 1.2 * area
    assert _judge(img, recent_area=recent)[0].status == BLOB_OK


def test_a_missing_led_leaves_the_others_right() -> None:
    img = _scene(CENTRES)  # all drawn, then LED 2 covered by a grey object
    cv2.rectangle(img, (120, 30), (140, 50), (110, 110, 110), -1)
    choices = _judge(img)
    assert choices[2].status == BLOB_MISSING
    for k in (0, 1, 3, 4):
        assert choices[k].status == BLOB_OK
        np.testing.assert_allclose(choices[k].blobs[0].centroid, CENTRES[k], atol=0.3)


def test_a_reflection_of_an_led_colour_is_ambiguous_until_tracking_resolves_it() -> None:
    img = _scene(CENTRES)
    _shaded_disc(img, np.array([170.0, 130.0]), 6.0, LED_COLORS[3])  # a same-size reflection
    choices = _judge(img)
    assert choices[3].status == BLOB_AMBIGUOUS and len(choices[3].blobs) == 2
    _, found = detect_colored_blobs(img, LED_COLORS)
    assert found[3]  # the old rule picked one of them silently
    last = np.full((5, 2), np.nan)
    last[3] = CENTRES[3] + [4.0, -3.0]  # where LED 3 was one frame ago
    choices = _judge(img, last_centroid=last)
    assert choices[3].status == BLOB_OK
    np.testing.assert_allclose(choices[3].blobs[0].centroid, CENTRES[3], atol=0.3)
    # If the blob where the LED was is cut, the whole reflection is not taken for it.
    cv2.rectangle(img, (57, 95), (70, 125), (90, 90, 90), -1)
    assert _judge(img, last_centroid=last)[3].status == BLOB_PARTIAL


def test_bad_blob_rules_raise() -> None:
    with pytest.raises(DrakeIbvsError, match="min_fill"):
        BlobRules(min_fill=1.5)
    with pytest.raises(DrakeIbvsError, match="max_jump_px"):
        BlobRules(max_jump_px=0.0)
