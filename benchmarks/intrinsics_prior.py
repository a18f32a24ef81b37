"""The weight of `bundle`'s square-pixel prior with two poses, measured on several task sets.

Usage::

    python benchmarks/intrinsics_prior.py                       # scales 0 10 20 40 80, 5 sets
    python benchmarks/intrinsics_prior.py --jobs 2              # what results/ holds
    python benchmarks/intrinsics_prior.py --scales 0 40 --sets 1:0 2:0 --tasks 50

With the paper's inputs (two poses, no extra poses) `bundle` adds to its fit a soft prior
that both cameras have square pixels, weighted by ``scale`` x F's epipolar RMS
(`drake_ibvs.geometry.bundle_estimator.INTRINSICS_PRIOR["two_poses"]`; 0 = no prior). For
every scale (``--scales``) and every task set (``--sets``, ``SEED:DRAWN``: task i is
``planner.make_task(SEED, i, DRAWN)`` without its extra poses, so ``S:0`` is the set that
``planner.py --seed S --extra-poses 0`` draws and ``0:6`` is planner.py's default set) it
plans every task at noise ``--noise`` (default 1: uniform +-1 px, then rounding) and reports
the failure rate (an exception or a mean intermediate-view error > ``--fail-px``), the
median error over the returned plans and the median latency. Tasks, noise, metrics and the
failure rule are planner.py's (its helpers are imported). The default sets are seeds 1-4,
held out from planner.py's default set 0:6, which is reported beside them. JSON goes to
``benchmarks/results/intrinsics_prior.json``; see benchmarks/README.md.
"""

from __future__ import annotations

import os

# One BLAS thread per process, as in planner.py (latency is per single-threaded call).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner as planner_bench  # noqa: E402

from drake_ibvs.geometry import bundle_estimator, plan_trajectory  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "intrinsics_prior.json"
DEFAULT_SETS = ("1:0", "2:0", "3:0", "4:0", "0:6")


def run_task(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Task ``job["index"]`` of one set, planned with every prior scale: flat records."""
    seed, drawn, index, views = job["seed"], job["drawn"], job["index"], job["views"]
    task = planner_bench.make_task(seed, index, drawn).with_extra_poses(0)
    measured = planner_bench.measure_task(task, seed, index, job["noise"])
    truth = task.true_views(views, task.ground_truth_mode())
    arguments = measured.plan_arguments(views, task.knot_index)
    records = []
    for scale in job["scales"]:
        bundle_estimator.INTRINSICS_PRIOR["two_poses"] = scale
        record = {"set": f"{seed}:{drawn}", "task": index, "scale": scale}
        record.update(
            planner_bench.measure_plan(
                plan_trajectory, arguments, "bundle", truth, task, job["fail_px"]
            )
        )
        records.append(record)
    return records


def summarise(records: list[dict[str, Any]], scales: Sequence[float], sets: Sequence[str]):
    """One row per (scale, set), plus the pooled rate of each scale over the sets."""
    rows = []
    for scale in scales:
        pooled = [r for r in records if r["scale"] == scale]
        for name in (*sets, "pooled"):
            sel = pooled if name == "pooled" else [r for r in pooled if r["set"] == name]
            errors = [r["error_px"] for r in sel if "error_px" in r]
            rows.append(
                {
                    "scale": scale,
                    "set": name,
                    "tasks": len(sel),
                    "failure_rate": float(np.mean([r["failed"] for r in sel])),
                    "exceptions": sum("error_px" not in r for r in sel),
                    "error_px": planner_bench.stats(errors),
                    "latency_ms": planner_bench.stats([r["latency_ms"] for r in sel]),
                }
            )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    fmt = planner_bench.format_number
    lines = [f"{'scale':>6}  {'set':>6}  {'n':>5}  {'fail%':>6}  {'err med':>8}  {'lat med':>8}"]
    for r in rows:
        lines.append(
            f"{r['scale']:>6g}  {r['set']:>6}  {r['tasks']:>5}  {100 * r['failure_rate']:>6.1f}  "
            f"{fmt(r['error_px']['median']):>8}  {fmt(r['latency_ms']['median']):>8}"
        )
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scales", type=float, nargs="+", default=[0.0, 10.0, 20.0, 40.0, 80.0])
    parser.add_argument("--sets", nargs="+", default=list(DEFAULT_SETS), help="SEED:DRAWN")
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--noise", default="1", help="uniform noise bound a in px (default 1)")
    parser.add_argument("--views", type=int, default=6)
    parser.add_argument("--fail-px", type=float, default=planner_bench.FAIL_PX)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    parser.add_argument("--records", action="store_true", help="store every run in the JSON")
    args = parser.parse_args(argv)
    for name in args.sets:
        seed, _, drawn = name.partition(":")
        if not (seed.isdigit() and drawn.isdigit()):
            parser.error(f"--sets takes SEED:DRAWN with two integers, got {name!r}")
    if args.tasks < 1 or args.jobs < 1:
        parser.error("--tasks and --jobs must be positive")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    jobs = [
        {
            "seed": int(name.split(":")[0]),
            "drawn": int(name.split(":")[1]),
            "index": index,
            "views": args.views,
            "noise": args.noise,
            "scales": args.scales,
            "fail_px": args.fail_px,
        }
        for name in args.sets
        for index in range(args.tasks)
    ]
    records = planner_bench.run_jobs(run_task, jobs, args.jobs)
    rows = summarise(records, args.scales, args.sets)
    print(format_table(rows))
    result = {
        "benchmark": "intrinsics_prior",
        "config": vars(args) | {"output": str(args.output)},
        "environment": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "wall_time_s": time.perf_counter() - started,
        "summary": rows,
    }
    if args.records:
        result["records"] = records
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
