"""Radial distortion on real data: OpenCV's stereo chessboard (its stored corners).

F's RMS symmetric epipolar distance over all 13 x 54 corner correspondences, for the raw
pixels, for the division model estimated from the correspondences alone
(``geometry.distortion.estimate_division_distortion``: from every pose's corners, and from the
first ``--poses`` poses only, as a plan sees them) and for OpenCV's own distortion
(``cv2.calibrateCamera`` per camera, then ``undistort_opencv``). Writes
results/distortion.json.

    python benchmarks/distortion.py [--poses 2 4 8]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from drake_ibvs.geometry.distortion import (
    estimate_division_distortion,
    undistort_division,
    undistort_opencv,
)
from drake_ibvs.geometry.epipolar import estimate_fundamental, symmetric_epipolar_distance

ROOT = Path(__file__).resolve().parents[1]
CORNERS = ROOT / "tests" / "data" / "stereo_chessboard_corners.json"
PATTERN = (9, 6)


def epipolar(left: np.ndarray, right: np.ndarray) -> dict[str, float]:
    """RMS, median and max symmetric epipolar distance (px) of F from these correspondences."""
    distance = symmetric_epipolar_distance(estimate_fundamental(left, right), left, right)
    return {
        "rms_px": float(np.sqrt(np.mean(distance**2))),
        "median_px": float(np.median(distance)),
        "max_px": float(distance.max()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "distortion.json"
    )
    args = parser.parse_args()
    document = json.loads(CORNERS.read_text())
    points, size = np.array(document["corners"]), tuple(document["image_size"])
    left, right = points[:, 0].reshape(-1, 2), points[:, 1].reshape(-1, 2)
    rows: dict[str, dict[str, float]] = {"raw": epipolar(left, right)}
    for count in [len(points), *args.poses]:
        k, _, _ = estimate_division_distortion(
            points[:count, 0].reshape(-1, 2), points[:count, 1].reshape(-1, 2), size
        )
        row = epipolar(undistort_division(left, k, size), undistort_division(right, k, size))
        rows[f"division, k from {count} poses"] = {"k": k, **row}
    grid = np.zeros((PATTERN[0] * PATTERN[1], 3), np.float32)
    grid[:, :2] = np.mgrid[: PATTERN[0], : PATTERN[1]].T.reshape(-1, 2)
    known, coefficients = [], []
    for side in (0, 1):
        images = [c[side].astype(np.float32) for c in points]
        _, K, d, _, _ = cv2.calibrateCamera([grid] * len(points), images, size, None, None)
        known.append(undistort_opencv(points[:, side].reshape(-1, 2), K, d))
        coefficients.append(d.ravel().tolist())
    rows["OpenCV coefficients"] = epipolar(*known)
    result = {"image_size": size, "opencv_coefficients": coefficients, "epipolar": rows}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"{'pixels':32s} {'k':>8s} {'rms px':>8s} {'median':>8s} {'max':>8s}")
    for name, row in rows.items():
        k = f"{row['k']:.4f}" if "k" in row else "-"
        print(
            f"{name:32s} {k:>8s} {row['rms_px']:8.3f} {row['median_px']:8.3f} {row['max_px']:8.3f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
