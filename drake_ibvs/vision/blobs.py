"""Coloured-blob (LED) detection by hue segmentation (OpenCV + numpy, no Drake).

Centroids use the pixel-centre convention of :mod:`drake_ibvs.vision.pinhole` (integer
coordinates are pixel centres, as ``cv2.moments`` reports them), so they compare directly with
:meth:`drake_ibvs.vision.pinhole.PinholeCamera.project`.

:func:`detect_colored_blobs` keeps the largest blob of each hue. :func:`find_blob_candidates`
reports every blob of each hue with its shape, and :func:`select_led_blobs` decides, per LED,
which blob is the LED or that none can be trusted (:class:`BlobRules`):

* **split**: a second blob of the LED's hue lies next to the largest (their enclosing circles
  less than one LED radius apart) and has at least ``split_fraction`` of its area: an occluder
  cuts the LED in two; either centroid is biased, so the LED is not seen;
* **partial**: the blob is not round: its area is below ``min_fill`` of its enclosing circle's
  (a whole disc fills 0.78-0.92 of it from 3 to 12 px radius, one cut by a third 0.55-0.67);
* **small**: its area is below ``min_area_ratio`` of the area expected from the LED's recent
  frames, or below ``min_area_ratio_others`` of the median area of the other LEDs in the same
  image (the LEDs are equal spheres at similar depths);
* **ambiguous**: several blobs of the hue pass these tests (a reflection, another object of
  the colour); the one nearest to the LED's last position is taken if it lies within
  ``max_jump_px`` of it and the next is at least twice as far; otherwise all are handed on
  (to the stereo check of ``StereoFeatureExtractor``) or the LED is not seen. Blobs smaller
  than ``distractor_fraction`` of the largest are specks, ignored.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from drake_ibvs.errors import DrakeIbvsError

__all__ = [
    "BLOB_AMBIGUOUS",
    "BLOB_MISSING",
    "BLOB_OK",
    "BLOB_PARTIAL",
    "BLOB_SMALL",
    "BLOB_SPLIT",
    "Blob",
    "BlobRules",
    "LedChoice",
    "detect_colored_blobs",
    "find_blob_candidates",
    "reference_hues",
    "select_led_blobs",
]

#: Per-LED verdicts of :func:`select_led_blobs` (module docstring).
BLOB_OK, BLOB_MISSING, BLOB_SPLIT, BLOB_PARTIAL, BLOB_SMALL, BLOB_AMBIGUOUS = range(6)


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
    labels_by_colour, m = _classify_pixels(
        image_rgb, colors, min_saturation, min_value, max_hue_distance, min_area
    )
    centroids = np.full((m, 2), np.nan)
    found = np.zeros(m, dtype=bool)
    for k in range(m):
        components = _colour_components(labels_by_colour, k, min_area)
        if components is None:
            continue
        labels, stats, cents, c0, r0 = components
        areas = stats[1:, cv2.CC_STAT_AREA]
        j = 1 + int(np.argmax(areas))
        if stats[j, cv2.CC_STAT_AREA] < min_area:
            continue
        if fill_holes:
            centroids[k] = _filled_component(labels, stats, j, c0, r0)[0]
        else:
            centroids[k] = (c0 + cents[j][0], r0 + cents[j][1])
        found[k] = True
    return centroids, found


def _colour_components(
    labels_by_colour: np.ndarray, k: int, min_area: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int] | None:
    """The 8-connected components of colour k's pixels: (labels, stats, centroids) of
    ``cv2.connectedComponentsWithStats`` over their bounding box, at offset (c0, r0); None
    when the colour has fewer than ``min_area`` pixels.

    Only the bounding box is labelled: every component of the colour lies in it, so the result
    is that of the whole image (an LED covers ~100 of the image's 9e4 pixels).
    """
    colour_mask = (labels_by_colour == k).view(np.uint8)
    if cv2.countNonZero(colour_mask) < min_area:
        return None
    c0, r0, w, h = cv2.boundingRect(colour_mask)
    mask = colour_mask[r0 : r0 + h, c0 : c0 + w]
    _, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return labels, stats, cents, c0, r0


def _filled_component(
    labels: np.ndarray, stats: np.ndarray, j: int, c0: int, r0: int
) -> tuple[tuple[float, float], float, float]:
    """Centroid (u, v), area and enclosing radius (pixels) of component j, holes filled.

    The radius is that of the smallest circle through the outline's pixel centres plus half a
    pixel (the extent of the pixels themselves).
    """
    x0, y0 = stats[j, cv2.CC_STAT_LEFT], stats[j, cv2.CC_STAT_TOP]
    w, h = stats[j, cv2.CC_STAT_WIDTH], stats[j, cv2.CC_STAT_HEIGHT]
    comp = (labels[y0 : y0 + h, x0 : x0 + w] == j).astype(np.uint8)
    # One pixel of padding: findContours treats the array border as background.
    comp = cv2.copyMakeBorder(comp, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(comp)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    mom = cv2.moments(filled, binaryImage=True)
    centroid = (
        c0 + x0 - 1 + mom["m10"] / mom["m00"],
        r0 + y0 - 1 + mom["m01"] / mom["m00"],
    )
    _, radius = cv2.minEnclosingCircle(np.concatenate(contours))
    return centroid, float(mom["m00"]), float(radius) + 0.5


def _classify_pixels(
    image_rgb: np.ndarray,
    colors: ArrayLike,
    min_saturation: float,
    min_value: float,
    max_hue_distance: float | None,
    min_area: int,
) -> tuple[np.ndarray, int]:
    """(H, W) uint8 colour index of every pixel (M: none) and M, validating the arguments."""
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
    return labels_by_colour, m


@dataclass(frozen=True)
class Blob:
    """One connected blob of an LED's hue.

    Attributes:
        centroid: (2,) pixels (u, v), holes filled.
        area: pixels, holes filled.
        radius: of the enclosing circle (pixels).
    """

    centroid: np.ndarray
    area: float
    radius: float

    @property
    def fill(self) -> float:
        """area / (pi radius^2): about 0.8-0.9 for a whole disc, less for a cut one."""
        return self.area / (np.pi * self.radius**2)


def find_blob_candidates(
    image_rgb: np.ndarray,
    colors: ArrayLike,
    min_saturation: float = 0.5,
    min_value: float = 0.1,
    max_hue_distance: float | None = None,
    min_area: int = 4,
    max_blobs: int = 4,
) -> list[list[Blob]]:
    """Every blob of each reference colour (the pixel classes of :func:`detect_colored_blobs`).

    Args:
        image_rgb, colors, min_saturation, min_value, max_hue_distance, min_area: as
            :func:`detect_colored_blobs` (holes are always filled).
        max_blobs: at most this many blobs per colour, the largest.

    Returns:
        Per colour (M lists), its blobs of at least ``min_area`` pixels, largest first; the
        first one's centroid is that of :func:`detect_colored_blobs`.
    """
    labels_by_colour, m = _classify_pixels(
        image_rgb, colors, min_saturation, min_value, max_hue_distance, min_area
    )
    blobs: list[list[Blob]] = []
    for k in range(m):
        components = _colour_components(labels_by_colour, k, min_area)
        found: list[Blob] = []
        if components is not None:
            labels, stats, _, c0, r0 = components
            areas = stats[1:, cv2.CC_STAT_AREA]
            for j in 1 + np.argsort(-areas, kind="stable")[:max_blobs]:
                if stats[j, cv2.CC_STAT_AREA] < min_area:
                    break
                centroid, area, radius = _filled_component(labels, stats, int(j), c0, r0)
                found.append(Blob(np.array(centroid), area, radius))
        blobs.append(found)
    return blobs


@dataclass(frozen=True)
class BlobRules:
    """When a blob is trusted as an LED (module docstring).

    Attributes:
        split_fraction: a second blob next to the largest with this fraction of its area
            means the LED is split.
        min_fill: least area / enclosing-circle area of a whole LED.
        min_area_ratio: least area relative to the LED's recent area.
        min_area_ratio_others: least area relative to the median of the other LEDs'.
        distractor_fraction: blobs below this fraction of the largest are ignored.
        max_jump_px: an LED moves at most this far between two frames (pixels).
    """

    split_fraction: float = 0.1
    min_fill: float = 0.7
    min_area_ratio: float = 0.5
    min_area_ratio_others: float = 0.35
    distractor_fraction: float = 0.25
    max_jump_px: float = 25.0

    def __post_init__(self) -> None:
        for name in (
            "split_fraction",
            "min_fill",
            "min_area_ratio",
            "min_area_ratio_others",
            "distractor_fraction",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise DrakeIbvsError(f"BlobRules.{name} must be in [0, 1], got {value}.")
        if not self.max_jump_px > 0.0:
            raise DrakeIbvsError(f"BlobRules.max_jump_px must be > 0, got {self.max_jump_px}.")


@dataclass(frozen=True)
class LedChoice:
    """What :func:`select_led_blobs` decided for one LED in one image.

    Attributes:
        status: ``BLOB_OK``, ``BLOB_MISSING``, ``BLOB_SPLIT``, ``BLOB_PARTIAL``, ``BLOB_SMALL``
            or ``BLOB_AMBIGUOUS``.
        blobs: the chosen blob (OK), the candidates (AMBIGUOUS), else empty.
    """

    status: int
    blobs: tuple[Blob, ...] = ()


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _whole(blob: Blob, rules: BlobRules, own_area: float, others_area: float) -> int:
    """``BLOB_OK`` or why ``blob`` is not a whole LED."""
    if blob.fill < rules.min_fill:
        return BLOB_PARTIAL
    if blob.area < rules.min_area_ratio * own_area:  # False for NaN
        return BLOB_SMALL
    if blob.area < rules.min_area_ratio_others * others_area:
        return BLOB_SMALL
    return BLOB_OK


def select_led_blobs(
    candidates: list[list[Blob]],
    rules: BlobRules = BlobRules(),  # noqa: B008 (frozen, immutable)
    recent_area: np.ndarray | None = None,
    last_centroid: np.ndarray | None = None,
) -> list[LedChoice]:
    """Decide, per LED of one image, which blob is the LED (module docstring).

    Args:
        candidates: from :func:`find_blob_candidates`, M lists.
        rules: the thresholds.
        recent_area: (M,) the LEDs' recent areas (pixels), NaN where unknown.
        last_centroid: (M, 2) their last accepted centroids (pixels), NaN where unknown.

    Returns:
        M choices.
    """
    m = len(candidates)
    own = [math.nan] * m if recent_area is None else [float(a) for a in recent_area]
    last = [None] * m if last_centroid is None else list(np.asarray(last_centroid, dtype=float))
    largest = [c[0].area if c and c[0].fill >= rules.min_fill else None for c in candidates]
    choices = []
    for k, blobs in enumerate(candidates):
        if not blobs:
            choices.append(LedChoice(BLOB_MISSING))
            continue
        big = blobs[0]
        others = [a for i, a in enumerate(largest) if i != k and a is not None]
        others_area = statistics.median(others) if len(others) >= 2 else math.nan
        split = any(
            b.area >= rules.split_fraction * big.area
            and _distance(b.centroid, big.centroid) < 2.0 * big.radius + b.radius
            for b in blobs[1:]
        )
        if split:
            choices.append(LedChoice(BLOB_SPLIT))
            continue
        considered = [b for b in blobs if b.area >= rules.distractor_fraction * big.area]
        verdicts = [_whole(b, rules, own[k], others_area) for b in considered]
        whole = [b for b, v in zip(considered, verdicts, strict=True) if v == BLOB_OK]
        where = last[k]
        if where is not None and math.isfinite(where[0]) and math.isfinite(where[1]):
            distance = [_distance(b.centroid, where) for b in considered]
            near = [d <= rules.max_jump_px for d in distance]
            if any(near) and not any(
                v == BLOB_OK and n for v, n in zip(verdicts, near, strict=True)
            ):
                # The blob where the LED was is not whole (cut, shrunk): a whole blob
                # elsewhere is not the LED.
                choices.append(LedChoice(verdicts[int(np.argmin(distance))]))
                continue
            if len(whole) > 1:
                ranked = sorted(whole, key=lambda b: _distance(b.centroid, where))
                d0, d1 = (_distance(b.centroid, where) for b in ranked[:2])
                if d0 <= rules.max_jump_px and d1 >= 2.0 * d0:
                    choices.append(LedChoice(BLOB_OK, (ranked[0],)))
                    continue
        if not whole:
            choices.append(LedChoice(verdicts[0]))
        elif len(whole) == 1:
            choices.append(LedChoice(BLOB_OK, (whole[0],)))
        else:
            choices.append(LedChoice(BLOB_AMBIGUOUS, tuple(whole)))
    return choices
