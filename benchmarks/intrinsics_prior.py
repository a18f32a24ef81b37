"""The weights of `bundle`'s camera priors with two poses, measured on several task sets.

Usage::

    python benchmarks/intrinsics_prior.py --jobs 2          # what results/ holds
    python benchmarks/intrinsics_prior.py --scales 0 40 --frame-priors none 5:1 --tasks 50

With the paper's inputs (two poses, no extra poses) `bundle` adds to its fit two soft priors
on the cameras, both weighted in units of F's epipolar RMS (so zero on exact images): square
pixels, weight ``scale`` (`drake_ibvs.geometry.bundle_estimator.INTRINSICS_PRIOR
["two_poses"]`; 0 = none), and the image frame, weights ``C:F`` for the principal point and
the log focal length (`FRAME_PRIOR["two_poses"]`; ``none`` = none). For every pair of a
scale (``--scales``) and a frame prior (``--frame-priors``) and every task set (``--sets``,
``SEED:DRAWN``: task i is ``planner.make_task(SEED, i, DRAWN)`` without its extra poses, so
``S:0`` is the set that ``planner.py --seed S --extra-poses 0`` draws and ``0:6`` is
planner.py's default set) it plans every task at noise ``--noise`` (default 1: uniform
+-1 px, then rounding) and reports the failure rate (an exception or a mean
intermediate-view error > ``--fail-px``), the median and p95 error over the returned plans
and the median latency. Tasks, noise, metrics and the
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


def _weights(frame: str) -> tuple[float, float]:
    centre, _, focal = frame.partition(":")
    return float(centre), float(focal)


def run_task(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Task ``job["index"]`` of one set, planned with every prior configuration: records."""
    seed, drawn, index, views = job["seed"], job["drawn"], job["index"], job["views"]
    task = planner_bench.make_task(seed, index, drawn).with_extra_poses(0)
    measured = planner_bench.measure_task(task, seed, index, job["noise"])
    truth = task.true_views(views, task.ground_truth_mode())
    arguments = measured.plan_arguments(views, task.knot_index)
    records = []
    for scale, frame in job["configs"]:
        bundle_estimator.INTRINSICS_PRIOR["two_poses"] = scale
        bundle_estimator.FRAME_PRIOR["two_poses"] = None if frame == "none" else _weights(frame)
        record = {"set": f"{seed}:{drawn}", "task": index, "scale": scale, "frame_prior": frame}
        record.update(
            planner_bench.measure_plan(
                plan_trajectory, arguments, "bundle", truth, task, job["fail_px"]
            )
        )
        records.append(record)
    return records


def summarise(records: list[dict[str, Any]], configs: Sequence[tuple], sets: Sequence[str]):
    """One row per (configuration, set), plus each configuration's pooled row."""
    rows = []
    for scale, frame in configs:
        pooled = [r for r in records if (r["scale"], r["frame_prior"]) == (scale, frame)]
        for name in (*sets, "pooled"):
            sel = pooled if name == "pooled" else [r for r in pooled if r["set"] == name]
            errors = [r["error_px"] for r in sel if "error_px" in r]
            rows.append(
                {
                    "scale": scale,
                    "frame_prior": frame,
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
    lines = [
        f"{'scale':>6}  {'frame':>6}  {'set':>6}  {'n':>5}  {'fail%':>6}  {'err med':>8}  "
        f"{'err p95':>8}  {'lat med':>8}"
    ]
    for r in rows:
        lines.append(
            f"{r['scale']:>6g}  {r['frame_prior']:>6}  {r['set']:>6}  {r['tasks']:>5}  "
            f"{100 * r['failure_rate']:>6.1f}  {fmt(r['error_px']['median']):>8}  "
            f"{fmt(r['error_px']['p95']):>8}  {fmt(r['latency_ms']['median']):>8}"
        )
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scales", type=float, nargs="+", default=[0.0, 40.0])
    parser.add_argument(
        "--frame-priors", nargs="+", default=["none", "5:1"], help="'none' or CENTRE:FOCAL"
    )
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
    for frame in args.frame_priors:
        try:
            frame == "none" or _weights(frame)
        except ValueError:
            parser.error(f"--frame-priors takes 'none' or CENTRE:FOCAL weights, got {frame!r}")
    if args.tasks < 1 or args.jobs < 1:
        parser.error("--tasks and --jobs must be positive")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    configs = [(scale, frame) for frame in args.frame_priors for scale in args.scales]
    jobs = [
        {
            "seed": int(name.split(":")[0]),
            "drawn": int(name.split(":")[1]),
            "index": index,
            "views": args.views,
            "noise": args.noise,
            "configs": configs,
            "fail_px": args.fail_px,
        }
        for name in args.sets
        for index in range(args.tasks)
    ]
    records = planner_bench.run_jobs(run_task, jobs, args.jobs)
    rows = summarise(records, configs, args.sets)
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
