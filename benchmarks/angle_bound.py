"""The rotation angle's error when the cameras are known: what the pixels alone allow.

An uncalibrated planner knows less than a calibrated one, so the angle error of the
calibrated maximum-likelihood motion on the same pixels bounds what any planner can reach
on them (up to its luck). For each task of ``planner.py`` (same ``--family``, seeds and
``--noise``), this fits the gripper's rigid motion and its points to the initial and goal
pixels of both cameras by least squares, with the true cameras (started from triangulated
points and the Kabsch fit between them), and writes the angle errors beside the default
planner's on the same tasks.

    python benchmarks/angle_bound.py --family turntable --tasks 60 --noise 0

Writes results/angle_bound.json and prints median / p90 / max of both.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares
from tqdm import tqdm

from drake_ibvs.geometry import plan_trajectory
from drake_ibvs.geometry.motion import rigid_motion
from drake_ibvs.geometry.triangulation import triangulate
from drake_ibvs.testing.synthetic_tasks import PlanningTask, StereoRig

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner as bench  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "angle_bound.json"


def calibrated_angle(rig: StereoRig, initial: np.ndarray, goal: np.ndarray) -> float:
    """The rotation angle (rad) of the least-squares rigid motion of `(2, M, 2)` pixels.

    Unknowns: the rotation vector and translation of the motion and the `(M, 3)` points at
    the initial pose; residuals: the pixel errors of both poses in the rig's known cameras.
    """
    homogeneous = [triangulate(rig.left, rig.right, *image) for image in (initial, goal)]
    source, target = (X[:, :3] / X[:, 3:] for X in homogeneous)
    R, t = rigid_motion(source, target)
    start = np.concatenate([cv2.Rodrigues(R)[0].ravel(), t, source.ravel()])

    def residuals(x: np.ndarray) -> np.ndarray:
        points = x[6:].reshape(-1, 3)
        moved = points @ cv2.Rodrigues(x[:3])[0].T + x[3:6]
        errors = [rig.project(points) - initial, rig.project(moved) - goal]
        return np.concatenate([e.ravel() for e in errors])

    fit = least_squares(residuals, start, method="lm", xtol=1e-12, ftol=1e-12)
    return float(np.linalg.norm(fit.x[:3]))


def measure(task: PlanningTask, index: int, args: argparse.Namespace) -> dict[str, float]:
    images = bench.measure_task(task, args.seed, index, args.noise)
    truth = task.true_rotation_angle
    bound = calibrated_angle(task.rig, images.initial, images.goal)
    record = {"task": index, "calibrated_deg": float(np.rad2deg(abs(bound - truth)))}
    try:
        plan = plan_trajectory(**images.plan_arguments(6, task.knot_index))
        record["planner_deg"] = float(np.rad2deg(abs(plan.rotation_angle - truth)))
    except Exception as exc:  # noqa: BLE001 - a refusal is recorded, not fatal
        record["planner_error"] = str(exc)[:200]
    return record


def summary(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, float)
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", choices=bench.FAMILIES, default="turntable")
    p.add_argument("--tasks", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", default="0", help="as planner.py's --noise (one value)")
    p.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    records = [
        measure(bench.make_task(args.seed, index, 0, args.family), index, args)
        for index in tqdm(range(args.tasks), desc="tasks", file=sys.stderr)
    ]
    planned = [r["planner_deg"] for r in records if "planner_deg" in r]
    result = {
        "benchmark": "angle_bound",
        "config": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "environment": {"python": platform.python_version(), "machine": platform.machine()},
        "calibrated_deg": summary([r["calibrated_deg"] for r in records]),
        "planner_deg": summary(planned),
        "planner_refused": len(records) - len(planned),
        "records": records,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    for name in ("calibrated_deg", "planner_deg"):
        s = result[name]
        print(f"{name:15s} median {s['median']:.3f}  p90 {s['p90']:.3f}  max {s['max']:.3f} deg")
    print(f"planner refused {result['planner_refused']}; wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
