"""Plan time and accuracy with many gripper points: the motion's point cap and its solve.

The paper-like tasks of ``planner.py`` with their five-point gripper replaced by ``--points``
points in a 12 cm cube (same rig and motion), planned with the default method at +-1 px.
Every configuration of the motion's point cap (``--caps``; 0: every point) and of the bundle
adjustment's step (``--solves``: ``blocks``, the points eliminated; ``dense``, the full
normal equations) plans the same images, the configurations interleaved task by task so
that a change of machine load falls on all of them alike.

    python benchmarks/many_points.py                     # 30 and 200 points, caps 12 40 0
    python benchmarks/many_points.py --points 40 --caps 12 40 --solves blocks dense

Writes results/many_points.json (every plan) and prints medians per configuration.
"""

from __future__ import annotations

import os

# One BLAS thread: the times are per call, single-threaded. Before numpy is imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from drake_ibvs.errors import DrakeIbvsError  # noqa: E402
from drake_ibvs.geometry import batched_lm  # noqa: E402
from drake_ibvs.geometry import planner as planner_module  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner as planner_bench  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "many_points.json"
GRIPPER_SIZE = 0.12  # m, side of the cube the points are drawn in
NOISE_PX = 1.0
DEFAULT_BLOCK_WORK = batched_lm.BLOCK_SOLVE_MIN_WORK


def plan_once(points: int, cap: int, solve: str, seed: int) -> dict:
    """One plan of task `seed` with `points` gripper points: time, view and angle error."""
    base = planner_bench.make_task(seed, 0, 0)
    rng = np.random.default_rng([seed, points])
    centre = base.points_initial.mean(axis=0)
    task = base.with_gripper(centre + rng.uniform(-GRIPPER_SIZE / 2, GRIPPER_SIZE / 2, (points, 3)))
    images = task.measure(NOISE_PX, np.random.default_rng([seed, 8]), True)
    planner_module.MAX_MOTION_POINTS = cap if cap > 0 else points
    batched_lm.BLOCK_SOLVE_MIN_WORK = np.inf if solve == "dense" else DEFAULT_BLOCK_WORK
    record = {"points": points, "cap": cap, "solve": solve, "seed": seed}
    start = time.perf_counter()
    try:
        plan = planner_module.plan_trajectory(**images.plan_arguments())
    except DrakeIbvsError as error:  # a refusal is an outcome, not a crash
        return record | {"latency_ms": 1e3 * (time.perf_counter() - start), "refused": str(error)}
    latency = time.perf_counter() - start
    views = np.linalg.norm(plan.views - task.true_views(6), axis=-1)
    return record | {
        "latency_ms": 1e3 * latency,
        "view_error_px": float(np.median(views)),
        "angle_error_deg": float(np.rad2deg(abs(plan.rotation_angle - task.angle))),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, nargs="+", default=[30, 200])
    parser.add_argument("--caps", type=int, nargs="+", default=[12, 40, 0])
    parser.add_argument("--solves", nargs="+", choices=("blocks", "dense"), default=["blocks"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    if min(args.points) < 5:
        parser.error("--points must be >= 5")
    configurations = [
        (points, cap, solve) for points in args.points for cap in args.caps for solve in args.solves
    ]
    started = time.perf_counter()
    records = []
    jobs = [(seed, *c) for seed in args.seeds for c in configurations]
    for seed, points, cap, solve in tqdm(jobs, desc="plans"):
        records.append(plan_once(points, cap, solve, seed))
    summary = []
    print(
        f"{'points':>6} {'cap':>5} {'solve':>6} {'refused':>7} {'ms med':>8} "
        f"{'view px med':>11} {'deg med':>8}"
    )
    for points, cap, solve in configurations:
        rows = [r for r in records if (r["points"], r["cap"], r["solve"]) == (points, cap, solve)]
        row = {
            "points": points,
            "cap": cap,
            "solve": solve,
            "plans": len(rows),
            "refused": sum("refused" in r for r in rows),
            "latency_ms_median": float(np.median([r["latency_ms"] for r in rows])),
        }
        planned = [r for r in rows if "refused" not in r]
        for key in ("view_error_px", "angle_error_deg"):
            values = [r[key] for r in planned]
            row[f"{key}_median"] = float(np.median(values)) if values else None
        summary.append(row)
        view, angle = row["view_error_px_median"], row["angle_error_deg_median"]
        print(
            f"{points:>6} {cap or 'all':>5} {solve:>6} {row['refused']:>7} "
            f"{row['latency_ms_median']:>8.0f} {'-' if view is None else f'{view:.2f}':>11} "
            f"{'-' if angle is None else f'{angle:.2f}':>8}"
        )
    document = {
        "benchmark": "many_points",
        "config": vars(args) | {"output": args.output.name, "noise_px": NOISE_PX},
        "environment": {"python": platform.python_version(), "machine": platform.machine()},
        "wall_time_s": time.perf_counter() - started,
        "summary": summary,
        "records": records,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(document, indent=1))
    print(f"{len(records)} plans in {document['wall_time_s']:.0f} s; wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
