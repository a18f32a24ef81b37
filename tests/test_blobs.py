"""Tests for drake_ibvs.vision.blobs on synthetic images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.vision.blobs import detect_colored_blobs, reference_hues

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
