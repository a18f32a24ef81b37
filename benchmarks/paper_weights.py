"""The weights w1, w2 of the paper's eq. 17 (`full` = C1 + w1 C2 + w2 C3), measured.

Usage::

    python benchmarks/paper_weights.py                  # 100 tasks, a = 1, the 6x6 grid, LM
                                                        # budgets 30 (the default) and 400
    python benchmarks/paper_weights.py --quick          # 20 tasks
    python benchmarks/paper_weights.py --jobs 2 --tasks 300   # results/paper_weights.json
    python benchmarks/paper_weights.py --w1 1 10 --w2 10 1e4 --budgets 15 30 60

For every (w1, w2) of the grid (``--w1``, ``--w2``; both default to ``--grid``, i.e.
{0, 1, 10, 100, 1e3, 1e4}) and every LM budget (``--budgets``, evaluations of eq. 17's
residuals), `plan_trajectory` runs with `make_full_estimator(w1, w2, budget)` on the
same paper-like tasks with the same noisy images; `linear` and `reprojection` are the
reference rows. Tasks, noise, metrics and failure rule are those of ``benchmarks/planner.py``
(its helpers are imported): task i is ``make_task(seed, i, 0)`` (the paper's inputs, no extra
poses), its images are ``measure_task(task, seed, i, "<a>")`` (uniform noise in [-a, a] px,
then rounding). The default seed is 1, not planner.py's 0, so the weights are chosen on tasks
the planner benchmark does not report.

Per row: failure rate (an exception, or a mean intermediate-view error > ``--fail-px``),
median / p95 of the intermediate-view error (px) and of the eigenvalue deviation (paper's
Table I) over the tasks that returned a result, the median rotation-angle error and the
median latency of one `plan_trajectory` call (ms, one BLAS thread). The best row of each
budget (marked '*') is the one with the lowest failure rate, ties (within one task) broken
by the median error. JSON goes to ``benchmarks/results/paper_weights.json``; see
benchmarks/README.md.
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

from drake_ibvs.geometry import paper_estimators, plan_trajectory  # noqa: E402
from drake_ibvs.geometry.planner import register_estimator  # noqa: E402

DEFAULT_GRID = (0.0, 1.0, 10.0, 100.0, 1e3, 1e4)
DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "paper_weights.json"
REFERENCE_METHODS = ("linear", "reprojection")


def _config_name(w1: float, w2: float, budget: int) -> str:
    return f"full[w1={w1:g},w2={w2:g},nfev={budget}]"


def run_task(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Every configuration on task ``job["index"]``: a list of flat records."""
    seed, index, views = job["seed"], job["index"], job["views"]
    task = planner_bench.make_task(seed, index, 0)
    measured = planner_bench.measure_task(task, seed, index, job["noise"])
    truth = task.true_views(views, task.ground_truth_mode())
    arguments = measured.plan_arguments(views, task.knot_index)
    configs: list[tuple[str, dict[str, Any]]] = [(m, {"method": m}) for m in REFERENCE_METHODS]
    for budget in job["budgets"]:
        for w1 in job["w1"]:
            for w2 in job["w2"]:
                name = _config_name(w1, w2, budget)
                register_estimator(name, paper_estimators.make_full_estimator(w1, w2, budget))
                configs.append((name, {"method": name, "w1": w1, "w2": w2, "budget": budget}))
    records = []
    for name, info in configs:
        record: dict[str, Any] = {"task": index, **info}
        record.update(
            planner_bench.measure_plan(
                plan_trajectory, arguments, name, truth, task, job["fail_px"]
            )
        )
        records.append(record)
    return records


def _median(values: Sequence[float]) -> float | None:
    return planner_bench.stats(values)["median"]


def _p95(values: Sequence[float]) -> float | None:
    return planner_bench.stats(values)["p95"]


def summarise(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per configuration, in first-seen order."""
    order: list[str] = []
    for r in records:
        if r["method"] not in order:
            order.append(r["method"])
    rows = []
    for name in order:
        group = [r for r in records if r["method"] == name]
        ok = [r for r in group if "error_px" in r]
        first = group[0]
        rows.append(
            {
                "method": name,
                "w1": first.get("w1"),
                "w2": first.get("w2"),
                "budget": first.get("budget"),
                "tasks": len(group),
                "exceptions": len(group) - len(ok),
                "failure_rate": sum(r["failed"] for r in group) / len(group),
                "error_px_median": _median([r["error_px"] for r in ok]),
                "error_px_p95": _p95([r["error_px"] for r in ok]),
                "eig_dev_median": _median([r["eig_dev"] for r in ok]),
                "eig_dev_p95": _p95([r["eig_dev"] for r in ok]),
                "angle_error_deg_median": _median([r["angle_error_deg"] for r in ok]),
                "det_negative": sum(bool(r["det_negative"]) for r in ok),
                "latency_ms_median": _median([r["latency_ms"] for r in group]),
            }
        )
    return rows


def best_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per LM budget, the `full` row with the lowest failure rate; ties (within one task)
    broken by the lower median error."""
    best = []
    for budget in dict.fromkeys(r["budget"] for r in rows if r["w1"] is not None):
        group = [r for r in rows if r["budget"] == budget and r["error_px_median"] is not None]
        if not group:
            continue
        slack = 1.0 / group[0]["tasks"] + 1e-12
        least = min(r["failure_rate"] for r in group)
        tied = [r for r in group if r["failure_rate"] <= least + slack]
        best.append(min(tied, key=lambda r: (r["error_px_median"], r["eig_dev_median"])))
    return best


def format_table(rows: list[dict[str, Any]], best: list[dict[str, Any]]) -> str:
    """Plain-text table, one line per configuration; the best per budget marked with '*'."""
    head = ("", "w1", "w2", "nfev", "fail%", "exc", "err med", "err p95", "eig med", "eig p95")
    head += ("dtheta med", "lat med ms")
    lines = []
    for r in rows:
        label = r["method"] if r["w1"] is None else "full"
        lines.append(
            (
                "*" if any(r is b for b in best) else "",
                label if r["w1"] is None else planner_bench.format_number(r["w1"]),
                "" if r["w2"] is None else planner_bench.format_number(r["w2"]),
                "" if r["budget"] is None else str(r["budget"]),
                f"{100 * r['failure_rate']:.1f}",
                str(r["exceptions"]),
                planner_bench.format_number(r["error_px_median"]),
                planner_bench.format_number(r["error_px_p95"]),
                planner_bench.format_number(r["eig_dev_median"]),
                planner_bench.format_number(r["eig_dev_p95"]),
                planner_bench.format_number(r["angle_error_deg_median"]),
                planner_bench.format_number(r["latency_ms_median"]),
            )
        )
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(head)]

    def join(cells: Sequence[str]) -> str:
        return "  ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True))

    return "\n".join([join(head), join(["-" * w for w in widths]), *map(join, lines)])


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--tasks", type=int, default=100, help="number of random tasks (100)")
    p.add_argument("--seed", type=int, default=1, help="run seed; task i uses rng([seed, i]) (1)")
    p.add_argument("--noise", default="1", help="noise label as in planner.py: 'exact' or a (1)")
    p.add_argument(
        "--grid", nargs="+", type=float, default=list(DEFAULT_GRID), help="w1 and w2 grid"
    )
    p.add_argument("--w1", nargs="+", type=float, help="w1 values (default: --grid)")
    p.add_argument("--w2", nargs="+", type=float, help="w2 values (default: --grid)")
    p.add_argument(
        "--budgets",
        nargs="+",
        type=int,
        default=[paper_estimators.MAX_EVALUATIONS, 400],
        help=f"LM evaluation budgets (default: the module's {paper_estimators.MAX_EVALUATIONS}, "
        "and 400)",
    )
    p.add_argument("--views", type=int, default=6, help="n, the number of view steps (6)")
    p.add_argument("--fail-px", type=float, default=planner_bench.FAIL_PX, help="(10 px)")
    p.add_argument("--quick", action="store_true", help="20 tasks (overrides --tasks)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (1 BLAS thread each)")
    p.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON output path")
    p.add_argument("--records", action="store_true", help="also store every run in the JSON")
    args = p.parse_args(argv)
    if args.quick:
        args.tasks = 20
    if args.tasks < 1 or args.jobs < 1 or args.views < 1 or min(args.budgets) < 1:
        p.error("--tasks, --jobs, --views and --budgets must be >= 1")
    args.w1 = args.grid if args.w1 is None else args.w1
    args.w2 = args.grid if args.w2 is None else args.w2
    if any(not np.isfinite(w) or w < 0 for w in [*args.w1, *args.w2]):
        p.error("--grid: weights must be finite and >= 0")
    planner_bench._noise_value(args.noise)  # validates the label
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    jobs = [
        {
            "seed": args.seed,
            "index": i,
            "noise": args.noise,
            "w1": args.w1,
            "w2": args.w2,
            "budgets": args.budgets,
            "views": args.views,
            "fail_px": args.fail_px,
        }
        for i in range(args.tasks)
    ]
    start = time.perf_counter()
    records = planner_bench.run_jobs(run_task, jobs, args.jobs)
    wall = time.perf_counter() - start
    records.sort(key=lambda r: r["task"])
    rows = summarise(records)
    best = best_rows(rows)
    doc: dict[str, Any] = {
        "benchmark": "paper_weights",
        "config": {
            "tasks": args.tasks,
            "seed": args.seed,
            "noise": args.noise,
            "w1": args.w1,
            "w2": args.w2,
            "budgets": args.budgets,
            "views": args.views,
            "fail_px": args.fail_px,
            "jobs": args.jobs,
            "task": {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in planner_bench.TASK_ARGS.items()
            },
            "module_defaults": {
                "w1": paper_estimators.DEFAULT_W1,
                "w2": paper_estimators.DEFAULT_W2,
                "max_evaluations": paper_estimators.MAX_EVALUATIONS,
                "tolerance": paper_estimators.TOLERANCE,
            },
        },
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "load_average": list(os.getloadavg()),
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        },
        "wall_time_s": wall,
        "summary": rows,
        "best": best,
    }
    if args.records:
        doc["records"] = records
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(args.output.suffix + ".tmp")
    tmp.write_text(json.dumps(planner_bench._clean(doc), indent=1, allow_nan=False))
    tmp.replace(args.output)
    print(format_table(rows, best))
    for row in best:
        print(
            f"best at budget {row['budget']}: w1 = {row['w1']:g}, w2 = {row['w2']:g} "
            f"({100 * row['failure_rate']:.1f} % failures, median error "
            f"{row['error_px_median']:.3g} px, eigenvalue deviation {row['eig_dev_median']:.3g})"
        )
    print(
        f"{args.tasks} tasks at a = {args.noise} in {wall:.1f} s (jobs={args.jobs}); "
        f"wrote {args.output}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
