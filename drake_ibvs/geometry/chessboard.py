"""Chessboard corners of a stereo image sequence (OpenCV), for weak calibration on real data."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from drake_ibvs.errors import DrakeIbvsError


def find_corners(image_path: str | Path, pattern: tuple[int, int]) -> np.ndarray:
    """`(N, 2)` sub-pixel inner-corner pixels of a chessboard image, in OpenCV's order."""
    image = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise DrakeIbvsError(f"cannot read the image {image_path}")
    found, corners = cv2.findChessboardCorners(image, pattern)
    if not found:
        raise DrakeIbvsError(f"no {pattern[0]}x{pattern[1]} chessboard found in {image_path}")
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    corners = cv2.cornerSubPix(image, corners, (11, 11), (-1, -1), criteria)
    return corners.reshape(-1, 2).astype(np.float64)


def stereo_corners(
    folder: str | Path, pattern: tuple[int, int] = (9, 6)
) -> tuple[np.ndarray, tuple[int, int]]:
    """Corners of every `leftNN.jpg`/`rightNN.jpg` pair: `(K, 2, N, 2)` and the image size."""
    folder = Path(folder)
    pairs = []
    for left in sorted(folder.glob("left*.jpg")):
        right = folder / left.name.replace("left", "right")
        if right.exists():
            pairs.append((find_corners(left, pattern), find_corners(right, pattern)))
    if not pairs:
        raise DrakeIbvsError(f"no leftNN.jpg / rightNN.jpg pairs in {folder}")
    height, width = cv2.imread(str(right), cv2.IMREAD_GRAYSCALE).shape
    return np.array(pairs), (width, height)
