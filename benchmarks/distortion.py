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
points, extra poses and calibration corners, removed before planning; the planner then
plans the raw pixels as well and compares): outcomes, angle errors and the median time per
plan.

With ``--evidence``, the score of the planner's test for a lens it does not model
(``geometry.distortion.lens_distortion_evidence``, raw pixels, no image size) on every
correspondence set a plan sees: the chessboard pairs (0 and 6 extra poses), the held-out
turntable windows (with ``--turntable PATH``, the sequence's folder) and the synthetic
paper-like tasks (``--tasks``, noise exact / 1 / 3 px, 0 and 6 extra poses) and turntable
tasks (+-0.5 px): pinhole cameras all but the chessboard's.

    python benchmarks/distortion.py [--poses 2 4 8] [--plans] [--evidence [--turntable DIR]]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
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
#: Warnings tallied by kind: the opening words of each of the planner's warnings.
WARNING_KINDS = {
    "the plan depends on the lens model": "lens changes the plan",
    "with the lens model": "lens fit poor, pinhole plan kept",
    "the gripper points are coplanar at the": "planar in one pose only",
    "the gripper points are nearly coplanar at the": "planar in one pose only",
    "the gripper points are nearly coplanar": "nearly planar",
    "the gripper points are coplanar": "planar, few extra poses",
    "the bundle adjustment's RMS": "poor fit",
    "the gripper turns by": "near a half turn",
    "the plan is uncertain": "uncertain views",
    "the correspondences fit a radially distorted lens": "lens the pinhole misses",
}


def warning_kind(warning: str) -> str:
    """The :data:`WARNING_KINDS` label of a warning (the longest matching opening)."""
    openings = [opening for opening in WARNING_KINDS if warning.startswith(opening)]
    return WARNING_KINDS[max(openings, key=len)] if openings else warning[:40]


def epipolar(left: np.ndarray, right: np.ndarray) -> dict[str, float]:
    """RMS, median and max symmetric epipolar distance (px) of F from these correspondences."""
    distance = symmetric_epipolar_distance(estimate_fundamental(left, right), left, right)
    return {
        "rms_px": float(np.sqrt(np.mean(distance**2))),
        "median_px": float(np.median(distance)),
        "max_px": float(distance.max()),
    }


def chessboard_plans() -> dict[str, dict]:
    """Per (extra poses, pixels): refused, warned, silent, silent > 3 deg, the angle error
    (median / p90 / max, deg) of the default plan of every chessboard pair, the median
    time per plan (ms), the plans carrying each kind of warning (:func:`warning_kind`) and
    every pair's outcome (its angle error in deg, or "refused", and its warnings' kinds)."""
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
            errors, refused, warned, times, kinds, outcomes = [], 0, 0, [], {}, {}
            for i, j in pairs:
                extra = chessboard_extra_poses(count, i, j, len(corners))
                arguments = real_data.chessboard_plan_arguments(corners, i, j, extra, indices)
                lens = {"image_size": size} if pixels == "division" else {}
                start = time.perf_counter()
                try:
                    plan = plan_trajectory(**arguments, **lens)
                except Exception:  # noqa: BLE001 - a refusal is an outcome
                    refused += 1
                    outcomes[f"{i}-{j}"] = "refused"
                    continue
                finally:
                    times.append(1e3 * (time.perf_counter() - start))
                error = abs(np.degrees(plan.rotation_angle) - rig.rotation_deg(i, j))
                warned += bool(plan.warnings)
                errors.append((error, bool(plan.warnings)))
                labels = sorted({warning_kind(w) for w in plan.warnings})
                for label in labels:
                    kinds[label] = kinds.get(label, 0) + 1
                outcomes[f"{i}-{j}"] = [round(float(error), 3), labels]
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
                "ms_per_plan_median": float(np.median(times)),
                "warnings_by_kind": dict(sorted(kinds.items())),
                "outcomes": outcomes,
            }
    return table


def evidence_scores(tasks: int, turntable: Path | None) -> dict[str, dict]:
    """Per data family: the lens test's scores (median / p90 / max) and how many fire."""
    from drake_ibvs.geometry.distortion import lens_distortion_evidence
    from drake_ibvs.geometry.planner import _correspondences  # the planner's own set
    from drake_ibvs.testing import real_data

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import planner as planner_bench
    from real_data import chessboard_extra_poses

    families: dict[str, list[dict]] = {}
    corners, size = real_data.load_chessboard_corners(CORNERS)
    rig = real_data.calibrate_chessboard_rig(corners, size)
    pairs = [(i, j) for i in range(len(corners)) for j in range(i + 1, len(corners))
             if rig.rotation_deg(i, j) >= 20.0]  # fmt: skip
    for count in (0, 6):
        families[f"chessboard, {count} extra"] = [
            real_data.chessboard_plan_arguments(
                corners, i, j, chessboard_extra_poses(count, i, j, len(corners))
            )
            for i, j in pairs
        ]
    if turntable is not None:
        sequence = real_data.load_turntable(turntable)
        families["turntable (real)"] = [
            {"initial": w.initial, "goal": w.goal, "calibration": w.calibration}
            for w in (
                real_data.turntable_window(sequence, a, n)
                for a, n in real_data.turntable_windows(sequence)
            )
        ]
    for noise in ("exact", "1", "3"):
        for extra in (0, 6):
            families[f"paper-like, {noise} px, {extra} extra"] = [
                planner_bench.measure_task(
                    planner_bench.make_task(0, i, extra), 0, i, noise
                ).plan_arguments()
                for i in range(tasks)
            ]
    families["turntable (synthetic), 0 px"] = [
        planner_bench.measure_task(
            planner_bench.make_task(0, i, 0, "turntable"), 0, i, "0"
        ).plan_arguments()
        for i in range(tasks)
    ]
    table = {}
    for name, plans in families.items():
        found = [
            lens_distortion_evidence(
                *_correspondences(
                    a["initial"], a["goal"], a.get("calibration"), a.get("extra_poses", ())
                )
            )
            for a in plans
        ]
        scores = np.array([e.score for e in found if e is not None])
        table[name] = {
            "plans": len(plans),
            "significant": sum(bool(e is not None and e.significant) for e in found),
            "score": [
                float(np.median(scores)),
                float(np.percentile(scores, 90)),
                float(scores.max()),
            ],  # fmt: skip
            "rms_gain_px_max": float(
                max(e.pinhole_rms_px - e.lens_rms_px for e in found if e is not None)
            ),
        }
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--plans", action="store_true", help="also plan every chessboard pair")
    parser.add_argument(
        "--evidence", action="store_true", help="also score the planner's lens test"
    )
    parser.add_argument("--tasks", type=int, default=30, help="synthetic tasks per family")
    parser.add_argument("--turntable", type=Path, help="the real turntable sequence's folder")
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
    if args.evidence:
        result["lens_evidence"] = evidence_scores(args.tasks, args.turntable)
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
            f"{median:.2f} / {p90:.2f} / {worst:.1f} deg; "
            f"{row['ms_per_plan_median']:.0f} ms per plan"
        )
        print(f"{'':16s} warnings: {row['warnings_by_kind']}")
    for name, row in result.get("lens_evidence", {}).items():
        median, p90, worst = row["score"]
        print(
            f"lens test, {name:34s} {row['significant']:3d} of {row['plans']:3d} fire; score "
            f"{median:7.1f} / {p90:7.1f} / {worst:7.1f}; RMS gain up to "
            f"{row['rms_gain_px_max']:.3f} px"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
