"""Radial distortion on real data: OpenCV's stereo chessboard (its stored corners).

F's RMS symmetric epipolar distance over all 13 x 54 corner correspondences, for the raw
pixels, for the division model estimated from the correspondences alone
(``geometry.distortion.estimate_division_distortion``: from every pose's corners, and from the
first ``--poses`` poses only, as a plan sees them) and for OpenCV's own distortion
(``cv2.calibrateCamera`` per camera, then ``undistort_opencv``). Writes
results/distortion.json.

With ``--plans``, also the planner (default method) on every chessboard pair of
``real_data.py`` (72 pairs, 0 and 6 extra poses), once on the raw pixels and once with
``image_size`` (the division model fitted to all of that plan's correspondences: gripper
points, extra poses and calibration corners, removed before planning): outcomes and angle
errors.

    python benchmarks/distortion.py [--poses 2 4 8] [--plans]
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


def chessboard_plans() -> dict[str, dict]:
    """Per (extra poses, pixels): refused, warned, silent, silent > 3 deg and the angle error
    (median / p90 / max, deg) of the default plan of every chessboard pair."""
    from drake_ibvs.geometry import plan_trajectory
    from drake_ibvs.testing import real_data

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from real_data import chessboard_extra_poses

    corners, size = real_data.load_chessboard_corners(CORNERS)
    rig = real_data.calibrate_chessboard_rig(corners, size)
    indices = real_data.chessboard_gripper_indices()
    pairs = [
        (i, j)
        for i in range(len(corners))
        for j in range(i + 1, len(corners))
        if rig.rotation_deg(i, j) >= 20.0
    ]
    table = {}
    for count in (0, 6):
        for pixels in ("raw", "division"):
            errors, refused, warned = [], 0, 0
            for i, j in pairs:
                extra = chessboard_extra_poses(count, i, j, len(corners))
                arguments = real_data.chessboard_plan_arguments(corners, i, j, extra, indices)
                lens = {"image_size": size} if pixels == "division" else {}
                try:
                    plan = plan_trajectory(**arguments, **lens)
                except Exception:  # noqa: BLE001 - a refusal is an outcome
                    refused += 1
                    continue
                error = abs(np.degrees(plan.rotation_angle) - rig.rotation_deg(i, j))
                warned += bool(plan.warnings)
                errors.append((error, bool(plan.warnings)))
            e = np.array([x[0] for x in errors])
            silent = np.array([not x[1] for x in errors])
            table[f"{count} extra, {pixels}"] = {
                "pairs": len(pairs),
                "refused": refused,
                "warned": warned,
                "silent": int(silent.sum()),
                "silent_over_3_deg": int(np.sum(silent & (e > 3))),
                "angle_error_deg": [
                    float(np.median(e)),
                    float(np.percentile(e, 90)),
                    float(e.max()),
                ],
            }
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--plans", action="store_true", help="also plan every chessboard pair")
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
    if args.plans:
        result["plans"] = chessboard_plans()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"{'pixels':32s} {'k':>8s} {'rms px':>8s} {'median':>8s} {'max':>8s}")
    for name, row in rows.items():
        k = f"{row['k']:.4f}" if "k" in row else "-"
        print(
            f"{name:32s} {k:>8s} {row['rms_px']:8.3f} {row['median_px']:8.3f} {row['max_px']:8.3f}"
        )
    for name, row in result.get("plans", {}).items():
        median, p90, worst = row["angle_error_deg"]
        print(
            f"{name:16s} refused {row['refused']:2d} warned {row['warned']:2d} silent "
            f"{row['silent']:2d} (> 3 deg: {row['silent_over_3_deg']:2d}); angle error "
            f"{median:.2f} / {p90:.2f} / {worst:.1f} deg"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
