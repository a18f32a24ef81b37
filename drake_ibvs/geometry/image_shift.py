"""A change of each image's pixel origin (and unit) to fit its points, and its undoing.

The planner's projective frame is built on the canonical cameras P = [I|0] of F in raw
pixels, which is ill conditioned when the points lie far from the pixel origin compared with
their spread (every u shifted by 1e4 px loses the motion), or when the points spread over
many thousand pixels. A translation of each image's coordinates keeps every pixel distance,
so every threshold in pixels means the same; a unit change (only for very large spreads)
scales the residuals it reports, which the planner scales back. The plan is made in the
changed coordinates and its cameras, F and H are mapped back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_ibvs.geometry.epipolar import canonical_cameras

#: Pixels farther from the origin than this multiple of their spread are shifted first. Images
#: with the origin at a corner stay below (their points' spread is a fair part of the image),
#: so ordinary inputs are planned exactly as given.
CENTRING_RATIO = 20.0
#: Points spread (RMS about their middle) wider than this many pixels are planned in a
#: unit of spread / TARGET_SPREAD_PX pixels.
MAX_SPREAD_PX = 2000.0
TARGET_SPREAD_PX = 100.0


@dataclass(frozen=True)
class ImageShift:
    """`offsets` `(2, 2)`: the (u, v) pixel subtracted from the left and the right image;
    `unit`: the pixels per unit of the changed coordinates (x_changed = (x - offset) / unit)."""

    offsets: np.ndarray
    unit: float = 1.0

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """`(3, 3)` S, S' with x_pixels = S x_shifted (left, right)."""
        out = []
        for offset in self.offsets:
            S = np.diag([self.unit, self.unit, 1.0])
            S[:2, 2] = offset
            out.append(S)
        return out[0], out[1]

    def shift(self, stereo: np.ndarray) -> np.ndarray:
        """Stereo pixels `(..., 2, M, 2)` (left, right on axis -3) in shifted coordinates."""
        return (stereo - self.offsets[:, None, :]) / self.unit

    def cameras(self, P: np.ndarray, P2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`(3, 4)` cameras of shifted pixels as cameras of the given pixels."""
        S, S2 = self.matrices
        return S @ P, S2 @ P2

    def fundamental(self, F: np.ndarray) -> np.ndarray:
        """F `(3, 3)` of shifted pixels as F of the given pixels (unit norm)."""
        S, S2 = self.matrices
        F_pixels = np.linalg.inv(S2).T @ F @ np.linalg.inv(S)
        return F_pixels / np.linalg.norm(F_pixels)

    def motion(self, H: np.ndarray, F: np.ndarray) -> np.ndarray:
        """H `(4, 4)` in the canonical frame of the shifted F, in the canonical frame of F
        of the given pixels: H_pixels = A H A^-1 with A mapping the one frame to the other."""
        P_shifted, P2_shifted = canonical_cameras(F)
        P_pixels, P2_pixels = self.cameras(P_shifted, P2_shifted)
        _, P2_canonical = canonical_cameras(self.fundamental(F))
        # P_canonical = [I|0], so A's first three rows are P_pixels; its last row a and the
        # scale s of the second camera solve P2_canonical A = s P2_pixels (12 equations).
        M2, e2 = P2_canonical[:, :3], P2_canonical[:, 3]
        system = np.zeros((12, 5))
        for column in range(4):
            system[3 * column : 3 * column + 3, column] = e2
            system[3 * column : 3 * column + 3, 4] = -P2_pixels[:, column]
        rhs = -(M2 @ P_pixels).T.ravel()
        solution = np.linalg.lstsq(system, rhs, rcond=None)[0]
        A = np.vstack([P_pixels, solution[:4]])
        H_pixels = A @ H @ np.linalg.inv(A)
        return H_pixels / np.linalg.norm(H_pixels)


def image_shift(images: np.ndarray, calibration: np.ndarray | None) -> ImageShift | None:
    """The shift of `(J, 2, M, 2)` gripper pixels (and `(2, N, 2)` calibration pixels) to the
    middle of each image's points, or None when they are near enough to the origin."""
    sides = np.swapaxes(images, 0, 1).reshape(2, -1, 2)
    if calibration is not None:
        sides = np.concatenate([sides, calibration], axis=1)
    middle = 0.5 * (sides.min(axis=1) + sides.max(axis=1))  # (2, 2)
    spread = np.sqrt(np.mean(np.sum((sides - sides.mean(axis=1, keepdims=True)) ** 2, axis=2)))
    if np.max(np.abs(sides)) <= CENTRING_RATIO * spread and spread <= MAX_SPREAD_PX:
        return None
    unit = spread / TARGET_SPREAD_PX if spread > MAX_SPREAD_PX else 1.0
    return ImageShift(np.round(middle), unit)
