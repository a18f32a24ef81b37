"""The loop under faults: each fault type at two severities, on random tasks and the paper
cases, planned + Broyden against plain IBVS with the exact J, and the rendered occlusion
scenario (benchmarks/README.md, "faults.py").

    python benchmarks/faults.py                       # 50 random tasks + both paper cases
    python benchmarks/faults.py --tasks 20 --jobs 2 --controllers planned+broyden
    python benchmarks/faults.py --faults occlusion --output benchmarks/results/faults_occlusion.json

Each fault starts 40 % of the way along the plan (``start_fraction: 0.4``) and hits both
cameras. The ``occlusion`` row injects nothing: it runs ``paper-occlusion`` alone, whose
rendered features lose an LED behind the gripper for 3 s mid-plan. Per cell (fault x severity
x controller): the share of runs that converged in view (with its 90 % Clopper-Pearson
interval), the median final joint error and the median knot-LED path deviation over those
runs, and how the runs ended (``status``). ``--seeds`` runs every task once per noise seed
(and the faults' own random draws), so that a cell's share does not rest on one noise draw
per task. JSON in
benchmarks/results/faults.json.
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402
from tqdm import tqdm  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "faults.json"
#: (fault, severity) -> the fault, placed at 40 % of the plan, both cameras.
FAULTS: dict[tuple[str, str], dict[str, Any] | None] = {
    ("none", "-"): None,
    ("dropout", "2 LEDs 1 s"): {"kind": "dropout", "count": 2, "duration": 1.0},
    ("dropout", "4 LEDs 3 s"): {"kind": "dropout", "count": 4, "duration": 3.0},
    ("outlier", "40 px 0.5 s"): {"kind": "outlier", "offset_px": 40.0, "duration": 0.5},
    ("outlier", "80 px 2 s"): {"kind": "outlier", "offset_px": 80.0, "duration": 2.0},
    ("frame_drop", "0.3 s"): {"kind": "frame_drop", "duration": 0.3},
    ("frame_drop", "1 s"): {"kind": "frame_drop", "duration": 1.0},
    ("noise_burst", "10 px 0.5 s"): {"kind": "noise_burst", "amplitude_px": 10.0, "duration": 0.5},
    ("noise_burst", "20 px 1 s"): {"kind": "noise_burst", "amplitude_px": 20.0, "duration": 1.0},
    ("estimator_reset", "once"): {"kind": "estimator_reset"},
    ("estimator_reset", "twice"): "twice",
    ("occlusion", "rendered, gripper hides 1 LED 3 s"): None,
}
#: The occlusion row's only task: rendered features, the arm's own body hides an LED.
OCCLUSION_TASK = "paper-occlusion"
#: The acceptance cells for planned + broyden: the smallest share that must converge.
TARGETS = {
    ("dropout", "2 LEDs 1 s"): 0.95,
    ("outlier", "40 px 0.5 s"): 0.95,
    ("frame_drop", "0.3 s"): 0.95,
    ("noise_burst", "10 px 0.5 s"): 0.90,
    ("estimator_reset", "once"): 0.90,
}


def _faults(key: tuple[str, str]) -> list[dict[str, Any]]:
    fault = FAULTS[key]
    if fault is None:
        return []
    if fault == "twice":
        return [
            {"kind": "estimator_reset", "start_fraction": 0.4},
            {"kind": "estimator_reset", "start_fraction": 0.7},
        ]
    return [{"start_fraction": 0.4, "cameras": "both", **fault}]


def run_cell(
    args: tuple[str, str, tuple[str, str], float | None, int | None],
) -> dict[str, Any]:
    """One run: (task, controller, fault key, duration or None, noise seed or None: the
    task's own) -> its row."""
    from drake_ibvs.diagram.simulate import simulate
    from drake_ibvs.diagram.tasks import load_task

    task, controller, key, duration, seed = args
    reference, jacobian = controller.split("+")
    overrides = {"planner": {"reference": reference}, "jacobian": jacobian, "faults": _faults(key)}
    if seed is not None:
        overrides["features"] = {"seed": seed}
    row: dict[str, Any] = {"task": task, "controller": controller, "fault": key[0],
                           "severity": key[1], "seed": seed}  # fmt: skip
    try:
        summary = simulate(load_task(task), overrides=overrides, duration=duration)
    except Exception as error:  # noqa: BLE001 - a failed run is a result
        row["error"] = f"{type(error).__name__}: {error}"
        return row
    row.update(summary.to_dict())
    row["converged_in_view"] = bool(summary.converged and not summary.fov_exit)
    return row


def _median(values: list[float]) -> float | None:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite)) if finite else None


def tally(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (fault, severity, controller)."""
    cells: dict[tuple[str, str, str], list[dict[str, Any]]] = collections.defaultdict(list)
    for row in rows:
        cells[(row["fault"], row["severity"], row["controller"])].append(row)
    out = []
    for (fault, severity, controller), runs in cells.items():
        good = [r for r in runs if r.get("converged_in_view")]
        interval = stats.binomtest(len(good), len(runs)).proportion_ci(0.9)
        out.append(
            {
                "fault": fault,
                "severity": severity,
                "controller": controller,
                "runs": len(runs),
                "converged_in_view": len(good),
                "success_rate": len(good) / len(runs),
                "success_interval_90": [interval.low, interval.high],
                "median_joint_error_rad": _median([r["final_joint_error_rad"] for r in good]),
                "median_path_deviation_mm": _median([r["max_path_deviation_mm"] for r in good]),
                "statuses": dict(
                    collections.Counter(r.get("status", "error") for r in runs).most_common()
                ),
                "target": TARGETS.get((fault, severity))
                if controller == "planned+broyden"
                else None,
            }
        )
    return out


def format_table(cells: list[dict[str, Any]]) -> str:
    lines = [
        "| fault | severity | controller | converged in view | median joint error (rad) | "
        "median path deviation (mm) | statuses |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        target = "" if c["target"] is None else (
            " PASS" if c["success_rate"] >= c["target"] else " FAIL"
        )  # fmt: skip
        joint = c["median_joint_error_rad"]
        path = c["median_path_deviation_mm"]
        low, high = c["success_interval_90"]
        statuses = ", ".join(f"{k} {v}" for k, v in c["statuses"].items())
        lines.append(
            f"| {c['fault']} | {c['severity']} | {c['controller']} | {c['converged_in_view']}/"
            f"{c['runs']} ({100 * c['success_rate']:.0f} %; 90 % CI "
            f"{100 * low:.0f}-{100 * high:.0f}){target} | "
            f"{'-' if joint is None else f'{joint:.4f}'} | "
            f"{'-' if path is None else f'{path:.1f}'} | {statuses} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=50, help="random tasks 0..N-1 (50)")
    parser.add_argument("--no-paper", action="store_true", help="leave out the paper cases")
    parser.add_argument("--controllers", nargs="+", default=["planned+broyden", "direct+true"])
    parser.add_argument("--faults", nargs="+", default=sorted({k[0] for k in FAULTS}))
    parser.add_argument("--severities", nargs="+", default=None, help="only these severities")
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated time limit (s; the tasks' own)"
    )
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        help="noise seeds: every task once per seed (default: each task's own seed)",
    )
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    tasks = ([] if args.no_paper else ["paper-case1", "paper-case2"]) + [
        f"random-{i}" for i in range(args.tasks)
    ]
    keys = [key for key in FAULTS if key[0] in args.faults]
    if args.severities is not None:
        keys = [key for key in keys if key[1] in args.severities]
    jobs = [
        (task, c, key, args.duration, seed)
        for seed in (args.seeds or [None])
        for key in keys
        for c in args.controllers
        for task in ([OCCLUSION_TASK] if key[0] == "occlusion" else tasks)
    ]
    wall = time.perf_counter()
    if args.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            rows = list(tqdm(pool.imap(run_cell, jobs), total=len(jobs), file=sys.stderr))
    else:
        rows = [run_cell(job) for job in tqdm(jobs, file=sys.stderr)]
    cells = tally(rows)
    result = {
        "config": {
            "tasks": sorted({job[0] for job in jobs}),
            "controllers": args.controllers,
            "faults": [list(k) for k in keys],
            "duration": args.duration,
            "seeds": args.seeds,
        },
        "environment": {
            "python": platform.python_version(),
            "machine": platform.machine(),
            "jobs": args.jobs,
        },  # fmt: skip
        "wall_time_s": time.perf_counter() - wall,
        "cells": cells,
        "runs": rows,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(format_table(cells))
    print(f"{len(rows)} runs in {result['wall_time_s']:.0f} s -> {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
