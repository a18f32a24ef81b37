"""Planned vs plain IBVS on many random tasks like the paper's (projected features).

Usage::

    python benchmarks/tasks.py                       # 50 tasks x the controllers -> JSON + table
    python benchmarks/tasks.py --tasks 200 --jobs 2
    python benchmarks/tasks.py --tasks 10 --controllers planned+broyden direct+true

Task i is ``drake_ibvs.diagram.tasks.random_task(i)``: paper-case1's cameras, servo and
settings with a random initial and goal pose near the paper's, the gripper moving >= 250 mm
and turning >= 45 deg, every LED in both images along the ideal straight path and during the
exploratory motions; its noise seed is i. Each controller runs it with ``simulate`` to
convergence, a field-of-view exit or the 30 s limit. Per controller: the fraction of tasks
that converge in view, that leave the image, and that end within 0.02 rad; the final joint
error and the knot LED's deviation from the straight line (median, 90th percentile) over the
converged runs. Writes ``results/tasks.json`` (``config``, ``environment``, ``tasks``, ``runs``,
``summary``); benchmarks/README.md ("tasks.py") has the results.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from importlib.metadata import version  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "tasks.json"
#: reference + Jacobian. planned + broyden / rls: the paper's method; planned + true: the same
#: plans with the exact J at the current q (ground truth: what the estimator costs); direct +
#: broyden: plain IBVS with the same estimated J; direct + true / true-desired: plain IBVS with
#: the exact J at the current q / the goal's J held constant (conventional IBVS; ground-truth
#: baselines).
CONTROLLERS = (
    "planned+broyden",
    "planned+rls",
    "planned+true",
    "direct+broyden",
    "direct+true",
    "direct+true-desired",
)
JOINT_ERROR_TARGET = 0.02


def run_task(args: tuple[int, str]) -> dict[str, Any]:
    """One task with one controller (picklable for multiprocessing)."""
    from drake_ibvs.diagram.simulate import simulate
    from drake_ibvs.diagram.tasks import random_task

    index, controller = args
    reference, jacobian = controller.split("+")
    row: dict[str, Any] = {"task": index, "controller": controller}
    try:
        summary = simulate(random_task(index), reference=reference, jacobian=jacobian)
        row["summary"] = summary.to_dict()
        for key in (
            "stop_reason",
            "final_tool_position_error_mm",
            "final_tool_rotation_error_deg",
            "final_q",
        ):
            row[key] = summary.details.get(key)
    except Exception as error:  # noqa: BLE001 - a failed run is a result
        row["error"] = f"{type(error).__name__}: {error}"
    return row


def _task_description(index: int) -> dict[str, Any]:
    from drake_ibvs.diagram.tasks import random_task

    scenario = random_task(index)
    return {
        "task": index,
        "description": scenario.description,
        "initial_q": scenario.initial_q,
        "goal_q": scenario.goal_q,
    }


def summarize(rows: list[dict[str, Any]], controllers: list[str]) -> list[dict[str, Any]]:
    """Per controller: rates over all tasks, errors over the converged runs."""
    out = []
    for controller in controllers:
        runs = [r for r in rows if r["controller"] == controller]
        done = [r["summary"] for r in runs if "summary" in r]
        good_rows = [
            r
            for r in runs
            if "summary" in r and r["summary"]["converged"] and not r["summary"]["fov_exit"]
        ]
        good = [r["summary"] for r in good_rows]
        errors = np.array([s["final_joint_error_rad"] for s in good])
        deviations = np.array([s["max_path_deviation_mm"] for s in good])
        tool_mm = np.array([r["final_tool_position_error_mm"] for r in good_rows])
        tool_deg = np.array([r["final_tool_rotation_error_deg"] for r in good_rows])

        def stats(values: np.ndarray) -> dict[str, float | None]:
            if values.size == 0:
                return {"median": None, "p90": None}
            return {
                "median": float(np.median(values)),
                "p90": float(np.percentile(values, 90)),
            }

        out.append(
            {
                "controller": controller,
                "tasks": len(runs),
                "errors": len(runs) - len(done),
                "converged_in_view": len(good),
                "fov_exit": sum(s["fov_exit"] for s in done),
                "within_joint_error_target": int(np.sum(errors <= JOINT_ERROR_TARGET)),
                "final_joint_error_rad": stats(errors),
                "final_tool_position_error_mm": stats(tool_mm),
                "final_tool_rotation_error_deg": stats(tool_deg),
                "max_path_deviation_mm": stats(deviations),
            }
        )
    return out


def _median_p90(stats: dict[str, float | None], spec: str) -> str:
    if stats["median"] is None:
        return "-"
    return f"{stats['median']:{spec}}/{stats['p90']:{spec}}"


def print_table(summary: list[dict[str, Any]]) -> None:
    header = (
        f"{'controller':20} {'converged':>9} {'fov exit':>8} {'<= 0.02 rad':>11} "
        f"{'q err (rad)':>13} {'tool (mm)':>11} {'tool (deg)':>11} {'path dev (mm)':>13}"
    )
    print(header)
    print("-" * len(header))
    for s in summary:
        n = s["tasks"]

        print(
            f"{s['controller']:20} {s['converged_in_view']:>4}/{n:<4} "
            f"{s['fov_exit']:>3}/{n:<4} {s['within_joint_error_target']:>6}/{n:<4} "
            f"{_median_p90(s['final_joint_error_rad'], '.3f'):>13} "
            f"{_median_p90(s['final_tool_position_error_mm'], '.1f'):>11} "
            f"{_median_p90(s['final_tool_rotation_error_deg'], '.1f'):>11} "
            f"{_median_p90(s['max_path_deviation_mm'], '.0f'):>13}"
        )
    print("(errors over the runs that converged in view: median/90th percentile)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=50, help="tasks 0 .. N-1")
    parser.add_argument(
        "--controllers", nargs="+", default=list(CONTROLLERS), choices=list(CONTROLLERS)
    )
    parser.add_argument("--jobs", type=int, default=1, help="parallel runs")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    if args.tasks < 1:
        parser.error("--tasks must be >= 1")

    started = time.perf_counter()
    jobs = [(i, c) for i in range(args.tasks) for c in args.controllers]
    print(f"{len(jobs)} runs ...", file=sys.stderr, flush=True)
    if args.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            rows = pool.map(run_task, jobs, chunksize=1)
    else:
        rows = [run_task(job) for job in jobs]
    summary = summarize(rows, args.controllers)
    print_table(summary)
    result = {
        "config": vars(args) | {"output": str(args.output)},
        "environment": {
            "python": platform.python_version(),
            "drake": version("drake"),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "load_average_at_end": list(os.getloadavg()),
        },
        "wall_time_s": time.perf_counter() - started,
        "tasks": [_task_description(i) for i in range(args.tasks)],
        "summary": summary,
        "runs": rows,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"\nwrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
