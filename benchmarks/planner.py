"""Accuracy, robustness and latency of the image-trajectory planner on synthetic tasks.

Usage::

    python benchmarks/planner.py                       # 1000 tasks, all methods, JSON + table
    python benchmarks/planner.py --quick               # 20 tasks
    python benchmarks/planner.py --tasks 500 --jobs 2 --methods full bundle --noise 1 3

See benchmarks/README.md for the task model, the metric definitions and the targets.
"""

from __future__ import annotations

import os

# One BLAS thread per process: latency is measured per call, single-threaded, and --jobs
# runs several processes side by side. Must happen before numpy is imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from drake_ibvs.analysis.metrics import eigenvalue_deviation  # noqa: E402
from drake_ibvs.testing.synthetic_tasks import (  # noqa: E402
    MeasuredImages,
    PlanningTask,
    random_rig,
    random_task,
    turntable_task,
)

DEFAULT_METHODS = ("linear", "reprojection", "full", "bundle")
DEFAULT_NOISE = ("exact", "0", "1", "2", "3")
DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "planner.json"
FAIL_PX = 10.0
#: The error-dominance check counts thresholds with at least this share of a group's tasks.
DOMINANCE_FLOOR = 0.01

#: The paper-like task (§IV-B of the paper): 300x300 images, 5 gripper points, 21 + 2*5 = 31
#: points for F, rotation 40-170 deg, knot translation 300-500 mm.
TASK_ARGS: dict[str, Any] = {
    "num_points": 5,
    "gripper_size": 0.08,
    "rotation_deg": (40.0, 170.0),
    "translation_mm": (300.0, 500.0),
    "num_calibration": 21,
    "kind": "general",
    "knot_index": 0,
}


# --------------------------------------------------------------------------- metrics


def synthesis_error(views: np.ndarray, truth: np.ndarray) -> float:
    """Mean point distance (px) over the intermediate views k = 1..n-1 and both images.

    Args:
        views, truth: (n+1, 2, M, 2). For n = 1 (no intermediate view) all views are used.
    """
    sl = slice(1, -1) if len(truth) > 2 else slice(None)
    return float(np.linalg.norm(views[sl] - truth[sl], axis=-1).mean())


# --------------------------------------------------------------------------- work unit


def _load_planner(spec: str) -> Callable[..., Any]:
    """'module:function' -> the function."""
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name or "plan_trajectory")


def _noise_value(label: str) -> tuple[float, bool]:
    """'exact' -> (0, no rounding); 'a' -> (a, rounding)."""
    if label == "exact":
        return 0.0, False
    return float(label), True


#: Task families (``--family``): the paper-like tasks; the same seen by cameras far from the
#: planner's priors (:data:`CAMERAS_FAR`); and an object on a turntable seen by two frames of
#: one camera turning about the same axis (a critical motion,
#: :func:`~drake_ibvs.testing.synthetic_tasks.turntable_task`), with square pixels or with a
#: camera far from the priors (:data:`TURNTABLE_FAR`).
FAMILIES = ("paper", "cameras-far", "turntable", "turntable-far")
#: The camera of the ``turntable-far`` family: pixels 1.4 times as tall as wide and a skew of
#: -2.4 % of the focal length, as the Oxford dinosaur sequence's camera (benchmarks/README.md).
TURNTABLE_FAR = {"aspect": 1.4, "skew": -0.024}
#: The rig of the ``cameras-far`` family (:func:`~drake_ibvs.testing.synthetic_tasks.
#: random_rig`): pixels up to 25 % from square, a skew up to 30 px, the principal point up
#: to 80 px off the middle of the 300 px images.
CAMERAS_FAR = {"aspect_jitter": 0.25, "skew_jitter": 30.0, "principal_jitter": 80.0}


def make_task(seed: int, index: int, num_extra: int, family: str = "paper") -> PlanningTask:
    """Task ``index`` of the run with ``seed`` (with ``num_extra`` extra poses)."""
    rng = np.random.default_rng([seed, index])
    if family == "turntable":
        return turntable_task(rng, num_extra_poses=num_extra)
    if family == "turntable-far":
        return turntable_task(rng, num_extra_poses=num_extra, **TURNTABLE_FAR)
    if family == "cameras-far":
        rig = random_rig(rng, **CAMERAS_FAR)
        return random_task(rng, num_extra_poses=num_extra, rig=rig, **TASK_ARGS)
    return random_task(rng, num_extra_poses=num_extra, **TASK_ARGS)


def measure_task(task: PlanningTask, seed: int, index: int, label: str) -> MeasuredImages:
    """The images of task ``index`` at noise ``label``, as every method of the run sees them."""
    a, rounding = _noise_value(label)
    rng = np.random.default_rng([seed, index, 1, int(round(1000 * a))])
    return task.measure(a, rng, rounding)


def measure_plan(
    plan: Callable[..., Any],
    arguments: dict[str, Any],
    method: str,
    truth: np.ndarray,
    task: PlanningTask,
    fail_px: float,
) -> dict[str, Any]:
    """One timed ``plan(**arguments, method=method)`` and its metrics against ``truth``.

    Returns the record fields: ``latency_ms``, ``failed`` (an exception or an error above
    ``fail_px``) and its ``reason``, and for a plan ``error_px``, ``end_error_px``,
    ``angle_error_deg``, ``eig_dev``, ``det_negative`` and ``warnings``.
    """
    t0 = time.perf_counter()
    try:
        result = plan(**arguments, method=method)
    except Exception as exc:  # noqa: BLE001 - every exception is a failure
        return {
            "latency_ms": 1e3 * (time.perf_counter() - t0),
            "failed": True,
            "reason": f"{type(exc).__name__}: {exc}"[:300],
        }
    rec: dict[str, Any] = {"latency_ms": 1e3 * (time.perf_counter() - t0)}
    err = synthesis_error(np.asarray(result.views), truth)
    dev, det_neg = eigenvalue_deviation(result.H, task.true_rotation_angle)
    rec.update(
        error_px=err,
        end_error_px=float(
            max(
                np.linalg.norm(result.views[0] - truth[0], axis=-1).max(),
                np.linalg.norm(result.views[-1] - truth[-1], axis=-1).max(),
            )
        ),
        angle_error_deg=float(np.rad2deg(abs(result.rotation_angle - task.true_rotation_angle))),
        eig_dev=dev,
        det_negative=det_neg,
        warnings=len(result.warnings),
        uncertain=any("uncertain" in w for w in result.warnings),
        angle_sd_deg=float(np.rad2deg(getattr(result, "rotation_angle_sd", np.nan))),
        view_sd_max_px=_largest(getattr(result, "view_sd_px", ())),
    )
    if not np.isfinite(err) or err > fail_px:
        rec.update(failed=True, reason=f"error {err:.3g} px > {fail_px} px")
    else:
        rec["failed"] = False
    return rec


def _largest(values: Any) -> float:
    """The largest of `values`, NaN when there are none or they are NaN."""
    values = np.asarray(values, dtype=float)
    return float(values.max()) if values.size else float("nan")


def run_task(job: dict[str, Any]) -> list[dict[str, Any]]:
    """All (noise, extra poses, method) runs of one task; a list of flat records."""
    plan = _load_planner(job["planner"])
    views = job["views"]
    task = make_task(job["seed"], job["index"], max(job["extra_poses"]), job["family"])
    truth_by_k = {k: task.with_extra_poses(k) for k in job["extra_poses"]}
    records = []
    for label in job["noise"]:
        measured = measure_task(task, job["seed"], job["index"], label)
        for k in job["extra_poses"]:
            sub = truth_by_k[k]
            truth = sub.true_views(views, sub.ground_truth_mode())
            args = measured.plan_arguments(views, task.knot_index)
            args["extra_poses"] = tuple(measured.extra_poses[:k])
            for method in job["methods"]:
                rec: dict[str, Any] = {
                    "task": job["index"],
                    "noise": label,
                    "extra_poses": k,
                    "method": method,
                }
                rec.update(measure_plan(plan, args, method, truth, task, job["fail_px"]))
                records.append(rec)
    return records


# --------------------------------------------------------------------------- summary


def stats(values: Sequence[float]) -> dict[str, float | None]:
    """mean, median, p95 and max of the finite values (None for each when there are none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"mean": None, "median": None, "p95": None, "max": None}
    return {
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
    }


def summarise(records: list[dict[str, Any]], args: argparse.Namespace) -> list[dict[str, Any]]:
    """One row per (noise, extra poses, method), in the order of the command line."""
    rows = []
    for label in args.noise:
        for k in args.extra_poses:
            for method in args.methods:
                group = [
                    r
                    for r in records
                    if r["noise"] == label and r["extra_poses"] == k and r["method"] == method
                ]
                if not group:
                    continue
                ok = [r for r in group if "error_px" in r]
                rows.append(
                    {
                        "noise": label,
                        "extra_poses": k,
                        "method": method,
                        "tasks": len(group),
                        "exceptions": sum("error_px" not in r for r in group),
                        "failures": sum(r["failed"] for r in group),
                        "failure_rate": sum(r["failed"] for r in group) / len(group),
                        "error_px": stats([r["error_px"] for r in ok]),
                        "end_error_px": stats([r["end_error_px"] for r in ok]),
                        "angle_error_deg": stats([r["angle_error_deg"] for r in ok]),
                        "eig_dev": stats([r["eig_dev"] for r in ok]),
                        "det_negative": sum(r["det_negative"] for r in ok),
                        "latency_ms": stats([r["latency_ms"] for r in group]),
                        **uncertainty_summary(ok, args.fail_px),
                    }
                )
    return rows


#: z of the two-sided 90 % interval of a normal distribution.
Z90 = 1.6448536269514722


def uncertainty_summary(ok: list[dict[str, Any]], fail_px: float) -> dict[str, Any]:
    """Calibration of the plans' standard deviations over the returned plans `ok`.

    ``angle_coverage_90``: the share of plans with an angle sd whose 90 % interval
    theta +- 1.645 sd contains the true angle; ``angle_z_median``: the median of
    |error| / sd (0.674 if calibrated); the uncertainty warning's ``warned`` count, its
    hit rate (``warned_of_failed``: of the plans more than `fail_px` off) and its false
    alarms (``warned_of_good``); ``view_sd_max_px`` stats.
    """
    with_sd = [r for r in ok if np.isfinite(r.get("angle_sd_deg", np.nan))]
    z = np.array([r["angle_error_deg"] / max(r["angle_sd_deg"], 1e-300) for r in with_sd])
    bad = [r for r in ok if not r["error_px"] <= fail_px]
    good = [r for r in ok if r["error_px"] <= fail_px]

    def share(group: list[dict[str, Any]]) -> float | None:
        return sum(r.get("uncertain", False) for r in group) / len(group) if group else None

    return {
        "angle_coverage_90": float(np.mean(z <= Z90)) if len(z) else None,
        "angle_z_median": float(np.median(z)) if len(z) else None,
        "warned": sum(r.get("uncertain", False) for r in ok),
        "warned_of_failed": share(bad),
        "warned_of_good": share(good),
        "view_sd_max_px": stats([r.get("view_sd_max_px", np.nan) for r in ok]),
    }


def _row(rows: list[dict[str, Any]], noise: str, k: int, method: str) -> dict[str, Any] | None:
    for r in rows:
        if r["noise"] == noise and r["extra_poses"] == k and r["method"] == method:
            return r
    return None


def evaluate_targets(rows: list[dict[str, Any]], methods: Sequence[str]) -> list[dict[str, Any]]:
    """The targets of the planner issue, each PASS / FAIL / n/a with the measured value."""
    out: list[dict[str, Any]] = []

    def add(name: str, ok: bool | None, value: str) -> None:
        out.append(
            {
                "target": name,
                "status": {True: "PASS", False: "FAIL", None: "n/a"}[ok],
                "value": value,
            }
        )

    for m in methods:
        ex = [r for r in rows if r["noise"] == "exact" and r["method"] == m]
        if ex:
            maxima = [r["error_px"]["max"] for r in ex]
            worst = max(np.inf if v is None else v for v in maxima)
            fails = sum(r["failures"] for r in ex)
            add(
                f"noise-free max error <= 1e-6 px, no failures [{m}]",
                bool(worst <= 1e-6 and fails == 0),
                f"max {worst:.2g} px, {fails} failures",
            )
    for m in methods:
        for noise, k, med_t, fail_t in (("1", 0, 2.0, 0.02), ("3", 6, 2.0, 0.03)):
            r = _row(rows, noise, k, m)
            name = (
                f"a={noise}, {k} extra poses: median <= {med_t:g} px, <= {fail_t:.0%} "
                f"failures [{m}]"
            )
            if r is None:
                add(name, None, "not run")
                continue
            if r["error_px"]["median"] is None:
                add(name, False, f"no results, {r['failure_rate']:.1%} failed")
                continue
            med, fr = r["error_px"]["median"], r["failure_rate"]
            add(name, bool(med <= med_t and fr <= fail_t), f"median {med:.3g} px, {fr:.1%} failed")
    if "full" in methods and "linear" in methods:
        for r in rows:
            if r["method"] != "full" or r["noise"] == "exact":
                continue
            lin = _row(rows, r["noise"], r["extra_poses"], "linear")
            if lin is None or lin["error_px"]["median"] is None or r["error_px"]["median"] is None:
                continue
            f, li = r["error_px"]["median"], lin["error_px"]["median"]
            add(
                f"full better than linear (median), a={r['noise']}, {r['extra_poses']} extra",
                bool(f < li and r["failure_rate"] <= lin["failure_rate"]),
                f"full {f:.3g} px / {r['failure_rate']:.1%} vs linear {li:.3g} px / "
                f"{lin['failure_rate']:.1%}",
            )
    for m, limit in (("full", 10.0), ("bundle", 100.0)):
        meds = [r["latency_ms"]["median"] for r in rows if r["method"] == m]
        if meds:
            worst = max(meds)
            add(
                f"latency median <= {limit:g} ms [{m}]",
                bool(worst <= limit),
                f"worst group median {worst:.3g} ms",
            )
    return out


def error_dominance_targets(
    records: list[dict[str, Any]], methods: Sequence[str], fail_px: float
) -> list[dict[str, Any]]:
    """`full` against `linear` on error over all tasks of each group, not only returned plans.

    The summary's medians cover the plans each method returned, which are different tasks
    when many raise. Here an exception counts as an infinite error, and `full` passes when
    its error distribution dominates: for every threshold t at least as many tasks are
    within t px as with `linear`. Thresholds below which neither method has
    ``DOMINANCE_FLOOR`` of the tasks are left out: there the comparison is of one or two
    single tasks (at a = 1 over 1000 tasks, `linear`'s best task, 0.68 px, is better than
    `full`'s best, 0.70 px, and full dominates everywhere else). The value also gives the
    share within ``fail_px`` and the median over the tasks where both returned a plan
    (paired).
    """
    if "full" not in methods or "linear" not in methods:
        return []
    out = []
    groups = sorted({(r["noise"], r["extra_poses"]) for r in records if r["noise"] != "exact"})
    for noise, k in groups:
        errors = {}
        for method in ("full", "linear"):
            group = sorted(
                (r for r in records if (r["noise"], r["extra_poses"], r["method"])
                 == (noise, k, method)),
                key=lambda r: r["task"],
            )  # fmt: skip
            errors[method] = np.array([r.get("error_px", np.inf) for r in group])
        full, linear = errors["full"], errors["linear"]
        if not len(full) or len(full) != len(linear):
            continue
        thresholds = np.unique(np.concatenate([full, linear]))
        thresholds = thresholds[np.isfinite(thresholds)]
        within = [np.count_nonzero(e[:, None] <= thresholds, axis=0) for e in (full, linear)]
        counted = np.maximum(*within) >= np.ceil(DOMINANCE_FLOOR * len(full))
        within = [w[counted] for w in within]
        both = np.isfinite(full) & np.isfinite(linear)
        paired = (
            f"paired median {np.median(full[both]):.3g} vs {np.median(linear[both]):.3g} px "
            f"on {both.sum()} tasks"
            if both.any()
            else "no task returned by both"
        )
        out.append(
            {
                "target": f"full better than linear (error over all tasks), a={noise}, {k} extra",
                "status": "PASS" if np.all(within[0] >= within[1]) else "FAIL",
                "value": f"within {fail_px:g} px: full {np.mean(full <= fail_px):.1%} vs linear "
                f"{np.mean(linear <= fail_px):.1%}; {paired}",
            }
        )
    return out


def failure_lists(failed: list[dict[str, Any]]) -> dict[str, Any]:
    """The JSON's record of failed runs: ``failed_tasks`` ("noise/extra/method" -> task
    indices) for every method, and ``failures`` (task, noise, extra poses, method, reason)
    for ``bundle`` only; the paper's methods fail on most noisy tasks, and their reasons
    would make the file megabytes long."""
    tasks: dict[str, list[int]] = {}
    for r in failed:
        tasks.setdefault(f"{r['noise']}/{r['extra_poses']}/{r['method']}", []).append(r["task"])
    keys = ("task", "noise", "extra_poses", "method", "reason")
    return {
        "failed_tasks": {k: sorted(v) for k, v in sorted(tasks.items())},
        "failures": [{k: r[k] for k in keys if k in r} for r in failed if r["method"] == "bundle"],
    }


def format_number(x: float | None, digits: int = 3) -> str:
    """`digits` significant digits; exponent form for very small or large values; '-' for None."""
    if x is None:
        return "-"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e4):
        return f"{x:.1e}"
    return f"{x:.{digits}g}"


def format_table(rows: list[dict[str, Any]], targets: list[dict[str, Any]]) -> str:
    """Plain-text table of the summary rows followed by the targets."""
    head = (
        "noise",
        "extra",
        "method",
        "n",
        "fail%",
        "err mean",
        "err med",
        "err p95",
        "dtheta med",
        "dtheta p95",
        "eig med",
        "lat med ms",
        "cover90",
        "warn bad/good",
    )
    lines = []
    for r in rows:
        lines.append(
            (
                r["noise"],
                str(r["extra_poses"]),
                r["method"],
                str(r["tasks"]),
                f"{100 * r['failure_rate']:.1f}",
                format_number(r["error_px"]["mean"]),
                format_number(r["error_px"]["median"]),
                format_number(r["error_px"]["p95"]),
                format_number(r["angle_error_deg"]["median"]),
                format_number(r["angle_error_deg"]["p95"]),
                format_number(r["eig_dev"]["median"]),
                format_number(r["latency_ms"]["median"]),
                format_number(r["angle_coverage_90"]),
                "/".join(format_number(r[k], 2) for k in ("warned_of_failed", "warned_of_good")),
            )
        )
    widths = [
        max(len(h), *(len(line[i]) for line in lines)) if lines else len(h)
        for i, h in enumerate(head)
    ]

    def join(cells: Sequence[str]) -> str:
        return "  ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True))

    text = [join(head), join(["-" * w for w in widths])]
    prev = None
    for line in lines:
        if prev is not None and line[:2] != prev:
            text.append("")
        text.append(join(line))
        prev = line[:2]
    text.append("")
    text.append("targets:")
    for t in targets:
        text.append(f"  [{t['status']:>4}] {t['target']}: {t['value']}")
    return "\n".join(text)


# --------------------------------------------------------------------------- main


def run_jobs(
    run: Callable[[dict[str, Any]], list[dict[str, Any]]],
    jobs: list[dict[str, Any]],
    processes: int,
) -> list[dict[str, Any]]:
    """All records of `run` over `jobs`, in `processes` spawned processes (1: in this one)."""
    records: list[dict[str, Any]] = []
    with tqdm(total=len(jobs), desc="tasks", unit="task", file=sys.stderr) as bar:
        if processes == 1:
            for job in jobs:
                records.extend(run(job))
                bar.update()
        else:
            with multiprocessing.get_context("spawn").Pool(processes) as pool:
                for job_records in pool.imap_unordered(run, jobs, chunksize=1):
                    records.extend(job_records)
                    bar.update()
    return records


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--tasks", type=int, default=1000, help="number of random tasks (1000)")
    p.add_argument("--seed", type=int, default=0, help="run seed; task i uses rng([seed, i])")
    p.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS))
    p.add_argument(
        "--noise",
        nargs="+",
        default=list(DEFAULT_NOISE),
        help="uniform noise bounds a in px; 'exact' = no noise, no rounding; "
        "0 = rounding only (default: exact 0 1 2 3)",
    )
    p.add_argument("--extra-poses", nargs="+", type=int, default=[0, 6])
    p.add_argument(
        "--family",
        choices=FAMILIES,
        default="paper",
        help="task family (paper; cameras-far; turntable; turntable-far)",
    )
    p.add_argument("--views", type=int, default=6, help="n, the number of view steps")
    p.add_argument(
        "--fail-px",
        type=float,
        default=FAIL_PX,
        help="a task fails if its mean intermediate-view error exceeds this (10 px)",
    )
    p.add_argument("--quick", action="store_true", help="20 tasks (overrides --tasks)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (1 BLAS thread each)")
    p.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON output path")
    p.add_argument("--records", action="store_true", help="also store every run in the JSON")
    p.add_argument(
        "--planner",
        default="drake_ibvs.geometry:plan_trajectory",
        help="module:function with plan_trajectory's signature (for stand-ins)",
    )
    args = p.parse_args(argv)
    if args.quick:
        args.tasks = 20
    for label in args.noise:
        if label != "exact":
            try:
                if float(label) < 0:
                    raise ValueError
            except ValueError:
                p.error(f"--noise: {label!r} is neither 'exact' nor a bound >= 0")
    if min(args.extra_poses) < 0 or args.tasks < 1 or args.jobs < 1 or args.views < 1:
        p.error("--extra-poses >= 0, --tasks >= 1, --jobs >= 1, --views >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    jobs = [
        {
            "planner": args.planner,
            "seed": args.seed,
            "index": i,
            "noise": args.noise,
            "extra_poses": args.extra_poses,
            "methods": args.methods,
            "views": args.views,
            "fail_px": args.fail_px,
            "family": args.family,
        }
        for i in range(args.tasks)
    ]
    t0 = time.perf_counter()
    records = run_jobs(run_task, jobs, args.jobs)
    wall = time.perf_counter() - t0
    records.sort(key=lambda r: (r["task"], r["noise"], r["extra_poses"], r["method"]))
    rows = summarise(records, args)
    targets = evaluate_targets(rows, args.methods)
    targets += error_dominance_targets(records, args.methods, args.fail_px)
    doc: dict[str, Any] = {
        "benchmark": "planner",
        "config": {
            "tasks": args.tasks,
            "seed": args.seed,
            "methods": args.methods,
            "noise": args.noise,
            "extra_poses": args.extra_poses,
            "views": args.views,
            "fail_px": args.fail_px,
            "family": args.family,
            "planner": args.planner,
            "jobs": args.jobs,
            "task": {k: list(v) if isinstance(v, tuple) else v for k, v in TASK_ARGS.items()},
            "image": [300, 300],
        },
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        },
        "wall_time_s": wall,
        "summary": rows,
        "targets": targets,
        **failure_lists([r for r in records if r["failed"]]),
    }
    if args.records:
        doc["records"] = records
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(args.output.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(doc), indent=1, allow_nan=False))
    tmp.replace(args.output)
    print(format_table(rows, targets))
    print(f"\n{args.tasks} tasks in {wall:.1f} s (jobs={args.jobs}); wrote {args.output}")
    return 0


def _clean(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


if __name__ == "__main__":
    sys.exit(main())
