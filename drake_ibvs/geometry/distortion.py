"""Radial lens distortion, removed from the pixels before planning.

Two ways: the one-parameter division model estimated together with F from the
correspondences alone (Fitzgibbon, CVPR 2001), centred at the image centre, which needs the
image size; or known OpenCV coefficients (`cv2.undistortPoints`), when the user has them.
Both return pixels of an ideal pinhole camera. `plan_trajectory(..., image_size=...)` does the
first itself, and maps its views back into the distorted image (:func:`distort_division`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize_scalar

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.epipolar import estimate_fundamental, symmetric_epipolar_distance

#: The search range of the division parameter, in units of the image's half diagonal
#: (lambda r^2 = -0.5 at the corners is a strong barrel distortion).
DIVISION_RANGE = (-0.6, 0.6)


def undistort_division(
    points: np.ndarray, distortion: float, image_size: tuple[int, int]
) -> np.ndarray:
    """Pixels `(..., 2)` without the division model's distortion x_u = c + d / (1 + k r^2).

    c is the image centre, d = x - c and r = |d| over the half diagonal of the
    `image_size` (width, height) image, so `distortion` k does not depend on the image scale.
    """
    points = np.asarray(points, dtype=np.float64)
    width, height = image_size
    centre = 0.5 * np.array([width, height], dtype=np.float64)
    half_diagonal = 0.5 * np.hypot(width, height)
    offset = points - centre
    radius2 = np.sum(offset**2, axis=-1, keepdims=True) / half_diagonal**2
    denominator = 1.0 + distortion * radius2
    if np.any(denominator <= 0):
        raise DrakeIbvsError(
            f"the division distortion {distortion:g} maps some pixels through infinity; "
            "it cannot describe this image"
        )
    return centre + offset / denominator


def distort_division(
    points: np.ndarray, distortion: float, image_size: tuple[int, int]
) -> np.ndarray:
    """The inverse of :func:`undistort_division`: ideal pixels `(..., 2)` back to the
    distorted image (on each ray from the centre, the root of k s_u s^2 - s + s_u = 0 that
    tends to s_u as k -> 0; r in units of the half diagonal)."""
    points = np.asarray(points, dtype=np.float64)
    width, height = image_size
    centre = 0.5 * np.array([width, height], dtype=np.float64)
    half_diagonal = 0.5 * np.hypot(width, height)
    offset = (points - centre) / half_diagonal
    radius = np.linalg.norm(offset, axis=-1, keepdims=True)  # s_u
    discriminant = 1.0 - 4.0 * distortion * radius**2
    if np.any(discriminant < 0):
        raise DrakeIbvsError(
            f"the division distortion {distortion:g} has no image of some of these pixels: "
            "they lie beyond the edge of what the lens can show"
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(
            np.abs(distortion * radius**2) > 1e-12,
            (1.0 - np.sqrt(discriminant)) / (2.0 * distortion * radius**2),
            1.0,
        )
    return centre + half_diagonal * offset * scale


def estimate_division_distortion(
    left: np.ndarray, right: np.ndarray, image_size: tuple[int, int], refine: bool = True
) -> tuple[float, np.ndarray, float]:
    """The division parameter k shared by both cameras, with F, from correspondences.

    `left`, `right` `(N, 2)` distorted pixels (N >= 8, e.g. every correspondence of a plan);
    k minimises the RMS symmetric epipolar distance of the F estimated from the undistorted
    points (a one-dimensional search over :data:`DIVISION_RANGE`, F by the normalised
    eight-point algorithm at each k, refined on the Sampson distance with `refine`).
    Returns k, F `(3, 3)` and that RMS (px).
    """
    left, right = np.asarray(left, np.float64), np.asarray(right, np.float64)
    if left.shape != right.shape or left.ndim != 2 or left.shape[1] != 2 or len(left) < 8:
        raise DrakeIbvsError("give (N, 2) left and right pixels with N >= 8 correspondences")
    width, height = image_size
    if not (width > 0 and height > 0):
        raise DrakeIbvsError(f"image_size must be (width, height) > 0, got {image_size}")

    def rms(distortion: float) -> float:
        try:
            a = undistort_division(left, distortion, image_size)
            b = undistort_division(right, distortion, image_size)
        except DrakeIbvsError:
            return np.inf
        F = estimate_fundamental(a, b, refine=refine)
        return float(np.sqrt(np.mean(symmetric_epipolar_distance(F, a, b) ** 2)))

    grid = np.linspace(*DIVISION_RANGE, 25)
    start = grid[int(np.argmin([rms(k) for k in grid]))]
    step = grid[1] - grid[0]
    fit = minimize_scalar(
        rms, bounds=(start - step, start + step), method="bounded", options={"xatol": 1e-5}
    )
    distortion = float(fit.x)
    a = undistort_division(left, distortion, image_size)
    b = undistort_division(right, distortion, image_size)
    return distortion, estimate_fundamental(a, b, refine=refine), float(fit.fun)


#: Raw pixels show a lens the pinhole model misses when the division model's F leaves a
#: sum of squared epipolar distances lower by more than this many of its own mean squares
#: (:func:`lens_distortion_evidence`; about chi-square units of one parameter). Pinhole
#: images score under 40 at +-1-3 px, a real turntable's camera under 80, OpenCV's stereo
#: chessboard rig (k1 = -0.27) about 1000 (benchmarks/README.md, "A lens the pinhole misses").
LENS_EVIDENCE = 200.0
#: ... and the RMS falls by at least this much (px): a smaller gain cannot bend a plan, and
#: on exact images the numerics alone make the ratio noisy.
LENS_EVIDENCE_MIN_GAIN_PX = 0.05


@dataclass(frozen=True)
class LensEvidence:
    """How much better a radial lens explains the correspondences than a pinhole.

    Attributes:
        distortion: the division parameter k, in units of the half diagonal of the pixels'
            bounding box (whose middle stands in for the image centre).
        pinhole_rms_px: the RMS symmetric epipolar distance of F from the raw pixels.
        lens_rms_px: the same after removing the fitted distortion.
        score: N (pinhole^2 / lens^2 - 1) for N correspondences.
    """

    distortion: float
    pinhole_rms_px: float
    lens_rms_px: float
    score: float

    @property
    def significant(self) -> bool:
        return bool(
            self.score > LENS_EVIDENCE
            and self.pinhole_rms_px - self.lens_rms_px > LENS_EVIDENCE_MIN_GAIN_PX
        )


def lens_distortion_evidence(left: np.ndarray, right: np.ndarray) -> LensEvidence | None:
    """:class:`LensEvidence` of `(N, 2)` raw correspondences, without the image size.

    The division model's centre is taken at the middle of the pixels' bounding box, and its
    scale from the box, so the test needs no image size; F is the linear eight-point
    estimate at each k (unrefined: the test compares the two fits, and is fast). None
    where F cannot be estimated (too few or degenerate correspondences).
    """
    left, right = np.asarray(left, np.float64), np.asarray(right, np.float64)
    if len(left) < 8:
        return None
    seen = np.vstack([left, right])
    low, high = seen.min(axis=0), seen.max(axis=0)
    extent = high - low
    if not np.all(extent > 0):
        return None
    offset = 0.5 * extent - 0.5 * (low + high)  # the box's middle to its half extent
    a, b = left + offset, right + offset
    try:
        F = estimate_fundamental(a, b, refine=False)
        pinhole = float(np.sqrt(np.mean(symmetric_epipolar_distance(F, a, b) ** 2)))
        distortion, _, lens = estimate_division_distortion(
            a, b, (float(extent[0]), float(extent[1])), refine=False
        )
    except DrakeIbvsError:
        return None
    if not (np.isfinite(pinhole) and np.isfinite(lens) and lens > 0):
        return None
    score = len(left) * (pinhole**2 / lens**2 - 1.0)
    return LensEvidence(distortion, pinhole, lens, float(score))


def lens_warning(evidence: LensEvidence | None) -> str | None:
    """The warning of raw pixels that a radial lens explains much better, else None."""
    if evidence is None or not evidence.significant:
        return None
    return (
        "the correspondences fit a radially distorted lens much better than a pinhole "
        f"camera (F's epipolar RMS {evidence.pinhole_rms_px:.2f} px, "
        f"{evidence.lens_rms_px:.2f} px with a one-parameter division model): the lens can "
        "bend this plan by degrees; give image_size=(width, height) to plan through a lens "
        "model, or undistort the pixels first"
    )


def undistort_opencv(
    points: np.ndarray, camera_matrix: np.ndarray, coefficients: np.ndarray
) -> np.ndarray:
    """Pixels `(..., 2)` of one camera without its known OpenCV distortion `coefficients`.

    `camera_matrix` `(3, 3)` and `coefficients` (k1, k2, p1, p2[, k3, ...]) as
    `cv2.calibrateCamera` gives them; the result is in the same pixel frame (P = K).
    """
    points = np.asarray(points, dtype=np.float64)
    camera_matrix = np.asarray(camera_matrix, dtype=np.float64)
    if camera_matrix.shape != (3, 3):
        raise DrakeIbvsError("camera_matrix must be a 3x3 matrix")
    flat = points.reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(
        flat, camera_matrix, np.asarray(coefficients, np.float64), P=camera_matrix
    )
    return ideal.reshape(points.shape)
