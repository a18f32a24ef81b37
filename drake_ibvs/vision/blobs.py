"""Coloured-blob (LED) detection by hue segmentation (OpenCV + numpy, no Drake).

Centroids use the pixel-centre convention of :mod:`drake_ibvs.vision.pinhole` (integer
coordinates are pixel centres, as ``cv2.moments`` reports them), so they compare directly with
:meth:`drake_ibvs.vision.pinhole.PinholeCamera.project`.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["detect_colored_blobs", "reference_hues"]


def _circular_hue_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| on the hue circle, degrees in [0, 180]."""
    d = np.abs(a - b) % 360.0
    return np.minimum(d, 360.0 - d)


def reference_hues(colors: ArrayLike, min_saturation: float = 0.5) -> np.ndarray:
    """Hue of each reference colour, degrees in [0, 360).

    Args:
        colors: (M, 3) RGB in [0, 1].
        min_saturation: every reference colour must be at least this saturated, otherwise
            its hue is not a usable signature.

    Returns:
        (M,) hues in degrees (OpenCV's HSV definition).
    """
    c = np.asarray(colors, dtype=float)
    if c.ndim != 2 or c.shape[1] != 3 or c.shape[0] == 0:
        raise DrakeIbvsError(f"colors must be an (M, 3) RGB array, got shape {c.shape}.")
    if not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 1:
        raise DrakeIbvsError("colors must be RGB values in [0, 1].")
    hsv = cv2.cvtColor(c.astype(np.float32)[None], cv2.COLOR_RGB2HSV)[0]
    low = hsv[:, 1] < min_saturation
    if np.any(low):
        raise DrakeIbvsError(
            f"colors {np.flatnonzero(low).tolist()} have saturation below {min_saturation}; "
            "hue segmentation needs saturated LED colours (e.g. (1, 0, 0), (0, 1, 0))."
        )
    return hsv[:, 0].astype(float)


def detect_colored_blobs(
    image_rgb: np.ndarray,
    colors: ArrayLike,
    min_saturation: float = 0.5,
    min_value: float = 0.1,
    max_hue_distance: float | None = None,
    min_area: int = 4,
    fill_holes: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Find the centroid of the blob of each reference colour.

    A pixel belongs to colour k when its saturation >= ``min_saturation``, its value >=
    ``min_value`` and colour k is the reference hue nearest to its hue, within
    ``max_hue_distance``. Hue is independent of brightness, so the dark and bright parts of a
    Phong-shaded LED sphere stay in the same class; a desaturated specular highlight leaves a
    hole that ``fill_holes`` closes. For each colour the largest 8-connected component with at
    least ``min_area`` pixels is kept and its centroid (first moments of the filled binary
    mask: area-weighted, sub-pixel) is returned.

    Args:
        image_rgb: (H, W, 3) or (H, W, 4) uint8 RGB(A) image (alpha ignored), e.g.
            ``ImageRgba8U.data``.
        colors: (M, 3) reference RGB colours in [0, 1].
        min_saturation: HSV saturation threshold in [0, 1]; the rest of the scene must stay
            below it (0.5 leaves margin over the < 0.3 of the work cell).
        min_value: HSV value threshold in [0, 1]; darker pixels have unreliable hue.
        max_hue_distance: hue tolerance in degrees; default ``min(30, half the smallest
            separation between reference hues)``.
        min_area: smallest accepted component, pixels.
        fill_holes: fill holes inside the component before taking moments.

    Returns:
        centroids: (M, 2) pixels (u, v), pixel-centre convention; NaN where not found.
        found: (M,) bool.
    """
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise DrakeIbvsError(
            f"image_rgb must be an (H, W, 3) or (H, W, 4) uint8 array, got shape {img.shape} "
            f"dtype {img.dtype}."
        )
    if min_area < 1:
        raise DrakeIbvsError(f"min_area must be >= 1 pixel, got {min_area}.")
    ref = reference_hues(colors, min_saturation)
    m = ref.shape[0]
    sep = _circular_hue_distance(ref[:, None], ref[None, :])
    min_sep = np.min(sep[~np.eye(m, dtype=bool)]) if m > 1 else 360.0
    if min_sep < 4.0:
        raise DrakeIbvsError(
            f"reference colours have hues only {min_sep:.1f} deg apart; they cannot be told "
            "apart by hue. Use distinct LED colours."
        )
    tol = min(30.0, 0.5 * min_sep) if max_hue_distance is None else float(max_hue_distance)

    # 8-bit HSV with the hue over the full byte (256 codes per turn): a quarter of the cost of
    # the float conversion, and every pixel is classified by a 256-entry table.
    rgb = cv2.cvtColor(img, cv2.COLOR_RGBA2RGB) if img.shape[2] == 4 else img
    hue, sat, val = cv2.split(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV_FULL))
    code_hues = np.arange(256) * (360.0 / 256.0)
    d = _circular_hue_distance(code_hues[:, None], ref[None, :])  # (256, M)
    hue_class = np.where(d.min(axis=1) <= tol, d.argmin(axis=1), m).astype(np.uint8)
    labels_by_colour = cv2.LUT(hue, hue_class)
    dull = (sat < round(255 * min_saturation)) | (val < round(255 * min_value))
    labels_by_colour[dull] = m

    centroids = np.full((m, 2), np.nan)
    found = np.zeros(m, dtype=bool)
    for k in range(m):
        colour_mask = (labels_by_colour == k).view(np.uint8)
        if cv2.countNonZero(colour_mask) < min_area:
            continue
        # Label only the bounding box of this colour's pixels (every component of the colour
        # lies in it, so the result is that of the whole image; an LED covers ~100 of the
        # image's 9e4 pixels).
        c0, r0, w, h = cv2.boundingRect(colour_mask)
        mask = colour_mask[r0 : r0 + h, c0 : c0 + w]
        _, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        j = 1 + int(np.argmax(areas))
        if stats[j, cv2.CC_STAT_AREA] < min_area:
            continue
        if fill_holes:
            x0, y0 = stats[j, cv2.CC_STAT_LEFT], stats[j, cv2.CC_STAT_TOP]
            w, h = stats[j, cv2.CC_STAT_WIDTH], stats[j, cv2.CC_STAT_HEIGHT]
            comp = (labels[y0 : y0 + h, x0 : x0 + w] == j).astype(np.uint8)
            # One pixel of padding: findContours treats the array border as background.
            comp = cv2.copyMakeBorder(comp, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
            contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            filled = np.zeros_like(comp)
            cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
            mom = cv2.moments(filled, binaryImage=True)
            centroids[k] = (
                c0 + x0 - 1 + mom["m10"] / mom["m00"],
                r0 + y0 - 1 + mom["m01"] / mom["m00"],
            )
        else:
            centroids[k] = (c0 + cents[j][0], r0 + cents[j][1])
        found[k] = True
    return centroids, found
