"""The planner on real cameras: rotation-angle and view errors against known motion.

Usage::

    python benchmarks/real_data.py                      # every dataset, method, extra poses
    python benchmarks/real_data.py --quick              # a few pairs / windows of each
    python benchmarks/real_data.py --datasets chessboard --methods full bundle --jobs 1
    python benchmarks/real_data.py --planner mypkg.planner:plan_trajectory

Datasets (see benchmarks/README.md, "real_data.py"):

- ``chessboard``: OpenCV's stereo chessboard sample, six board corners as the gripper, every
  pair of poses (i < j) that turns 20 deg or more, with 0 and 6 extra poses (the six poses after
  j in cyclic order, i and j left out). Truth: OpenCV's calibration of the rig from all images.
- ``turntable``: a real turntable sequence (benchmarks/data/), frames a and a+1 as the rig,
  the object turning between (a, a+1) and (a+n, a+n+1). Truth: the sequence's cameras.

The planner sees pixels only. Writes results/real_data.json and prints the tables.
"""

from __future__ import annotations

import os

# One BLAS thread per process (--jobs runs several side by side). Before numpy is imported.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from drake_ibvs.errors import DrakeIbvsError  # noqa: E402
from drake_ibvs.testing import real_data  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner as planner_bench  # noqa: E402

DEFAULT_METHODS = ("linear", "reprojection", "full", "bundle")
DEFAULT_DATASETS = ("chessboard", "turntable")
DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "real_data.json"
DEFAULT_TURNTABLE = Path(__file__).resolve().parent / "data" / "dinosaur"
#: Pairs of the chessboard that turn at least this much (72 of the 78 pairs).
MIN_ROTATION_DEG = 20.0
#: A plan whose angle error exceeds this without a warning counts as a silent bad plan.
BAD_ANGLE_DEG = 3.0
#: Every this-many-th chessboard pair / turntable window with --quick.
QUICK_STRIDE = 8


# --------------------------------------------------------------------------- one plan


def load_planner(spec: str) -> Callable[..., Any]:
    """'module:function' -> the function (default name: plan_trajectory)."""
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name or "plan_trajectory")


def view_error_px(views: np.ndarray, truth: np.ndarray) -> float:
    """Mean point distance (px) over the intermediate views k = 1..n-1, both images.

    Args:
        views, truth: `(n + 1, 2, M, 2)`; for n = 1 every view counts.
    """
    inner = slice(1, -1) if len(truth) > 2 else slice(None)
    return float(np.linalg.norm(views[inner] - truth[inner], axis=-1).mean())


def measure_plan(
    plan: Callable[..., Any],
    arguments: dict[str, Any],
    method: str,
    true_deg: float,
    truth: np.ndarray | None,
) -> dict[str, Any]:
    """One ``plan(**arguments, method=method)`` and its errors against the truth.

    ``outcome`` is "raised" (a DrakeIbvsError), "crashed" (any other exception), "warned"
    (the plan carries warnings, or Python warnings were issued) or "silent".
    """
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as issued:
        warnings.simplefilter("always")
        try:
            result = plan(**arguments, method=method)
        except DrakeIbvsError as error:
            return {
                "outcome": "raised",
                "message": str(error)[:400],
                "latency_ms": 1e3 * (time.perf_counter() - t0),
            }
        except Exception as error:  # noqa: BLE001 - a crash is a result here
            return {
                "outcome": "crashed",
                "message": f"{type(error).__name__}: {error}"[:400],
                "latency_ms": 1e3 * (time.perf_counter() - t0),
            }
    latency = 1e3 * (time.perf_counter() - t0)
    messages = [*result.warnings, *(str(w.message) for w in issued)]
    planned_deg = float(np.rad2deg(result.rotation_angle))
    record = {
        "outcome": "warned" if messages else "silent",
        "planned_deg": planned_deg,
        "angle_error_deg": abs(planned_deg - true_deg),
        "kind": getattr(result, "kind", None),
        "latency_ms": latency,
    }
    sd = float(getattr(result, "rotation_angle_sd", np.nan))
    if np.isfinite(sd):  # the plan's own standard deviation of its angle
        record["angle_sd_deg"] = float(np.rad2deg(sd))
    if truth is not None:
        record["view_error_px"] = view_error_px(np.asarray(result.views), truth)
    if messages:
        record["message"] = " | ".join(messages)[:400]
    return record


# --------------------------------------------------------------------------- datasets


def chessboard_cases(path: Path, quick: bool) -> list[dict[str, Any]]:
    """The chessboard pairs (i < j) that turn >= MIN_ROTATION_DEG, as jobs."""
    corners, size = real_data.load_chessboard_corners(path)
    rig = real_data.calibrate_chessboard_rig(corners, size)
    pairs = [
        (i, j)
        for i in range(len(corners))
        for j in range(i + 1, len(corners))
        if rig.rotation_deg(i, j) >= MIN_ROTATION_DEG
    ]
    if quick:
        pairs = pairs[::QUICK_STRIDE]
    return [{"dataset": "chessboard", "path": str(path), "pair": pair} for pair in pairs]


def chessboard_extra_poses(count: int, initial: int, goal: int, poses: int) -> tuple[int, ...]:
    """The `count` poses after `goal` in cyclic order, `initial` and `goal` left out."""
    order = [(goal + s) % poses for s in range(1, poses)]
    return tuple(p for p in order if p != initial)[:count]


_CHESSBOARD_CACHE: dict[str, tuple[np.ndarray, Any]] = {}


def run_chessboard(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Every (extra poses, method) plan of one chessboard pair."""
    if job["path"] not in _CHESSBOARD_CACHE:
        corners, size = real_data.load_chessboard_corners(job["path"])
        rig = real_data.calibrate_chessboard_rig(corners, size)
        _CHESSBOARD_CACHE[job["path"]] = (corners, rig)
    corners, rig = _CHESSBOARD_CACHE[job["path"]]
    plan = load_planner(job["planner"])
    initial, goal = job["pair"]
    indices = real_data.chessboard_gripper_indices()
    true_deg = rig.rotation_deg(initial, goal)
    truth = rig.true_views(initial, goal, indices, job["views"])
    numbers = real_data.CHESSBOARD_IMAGE_NUMBERS
    records = []
    for count in job["extra_poses"]:
        extra = chessboard_extra_poses(count, initial, goal, len(corners))
        args = real_data.chessboard_plan_arguments(corners, initial, goal, extra, indices)
        args["views"] = job["views"]
        for method in job["methods"]:
            record = {
                "dataset": "chessboard",
                "case": f"{numbers[initial]:02d}->{numbers[goal]:02d}",
                "extra_poses": count,
                "extra": [numbers[p] for p in extra],
                "method": method,
                "true_deg": true_deg,
            }
            record.update(measure_plan(plan, args, method, true_deg, truth))
            records.append(record)
    return records


def turntable_cases(path: Path, quick: bool) -> list[dict[str, Any]]:
    """The turntable windows (a, n) of the sequence at `path`, as jobs."""
    sequence = real_data.load_turntable(path)
    windows = real_data.turntable_windows(sequence)
    if quick:
        windows = windows[::QUICK_STRIDE]
    return [{"dataset": "turntable", "path": str(path), "window": w} for w in windows]


_TURNTABLE_CACHE: dict[str, Any] = {}


def run_turntable(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Every method's plan of one turntable window: with no extra poses (the protocol), and
    with --turntable-between also with the intermediate turns as extra poses ("between")."""
    if job["path"] not in _TURNTABLE_CACHE:
        _TURNTABLE_CACHE[job["path"]] = real_data.load_turntable(job["path"])
    sequence = _TURNTABLE_CACHE[job["path"]]
    plan = load_planner(job["planner"])
    start, step = job["window"]
    window = real_data.turntable_window(
        sequence,
        start,
        step,
        job["views"],
        job.get("max_points", real_data.TURNTABLE_MAX_POINTS),
        job.get("selection", "spread"),
    )
    settings = {0: ()}
    if job.get("between"):
        settings["between"] = tuple(window.between)
    records = []
    for setting, extra in settings.items():
        args = {
            "initial": window.initial,
            "goal": window.goal,
            "calibration": window.calibration,
            "extra_poses": extra,
            "views": job["views"],
        }
        for method in job["methods"]:
            record = {
                "dataset": "turntable",
                "case": f"a={start} n={step}",
                "extra_poses": setting,
                "method": method,
                "true_deg": window.true_deg,
                "points": int(window.initial.shape[1]),
                "calibration_points": int(window.calibration.shape[1]),
            }
            record.update(measure_plan(plan, args, method, window.true_deg, window.true_views))
            records.append(record)
    return records


def run_job(job: dict[str, Any]) -> list[dict[str, Any]]:
    """The records of one job (a chessboard pair or a turntable window)."""
    return {"chessboard": run_chessboard, "turntable": run_turntable}[job["dataset"]](job)


# --------------------------------------------------------------------------- summary


def percentiles(values: Sequence[float]) -> dict[str, float | None]:
    """median, p90 and max of the finite values (None when there are none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"median": None, "p90": None, "max": None}
    return {
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "max": float(v.max()),
    }


def summarise(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (dataset, extra poses, method), in the order the records first appear."""
    keys: list[tuple[str, int, str]] = []
    for r in records:
        key = (r["dataset"], r["extra_poses"], r["method"])
        if key not in keys:
            keys.append(key)
    rows = []
    for dataset, extra, method in keys:
        group = [
            r
            for r in records
            if (r["dataset"], r["extra_poses"], r["method"]) == (dataset, extra, method)
        ]
        planned = [r for r in group if "angle_error_deg" in r]
        count = {
            o: sum(r["outcome"] == o for r in group)
            for o in ("raised", "crashed", "warned", "silent")
        }
        rows.append(
            {
                "dataset": dataset,
                "extra_poses": extra,
                "method": method,
                "cases": len(group),
                **count,
                "failures": count["raised"] + count["crashed"],
                "silent_bad": sum(
                    r["outcome"] == "silent" and r["angle_error_deg"] > BAD_ANGLE_DEG
                    for r in planned
                ),
                "angle_error_deg": percentiles([r["angle_error_deg"] for r in planned]),
                "view_error_px": percentiles([r.get("view_error_px") for r in planned]),
                "signed_error_deg_median": (
                    float(np.median([r["planned_deg"] - r["true_deg"] for r in planned]))
                    if planned
                    else None
                ),
                "angle_coverage_90": coverage_90(planned),
                "latency_ms_median": float(np.median([r["latency_ms"] for r in group])),
            }
        )
    return rows


def coverage_90(records: list[dict[str, Any]]) -> float | None:
    """The share of `records` with an angle sd whose 90 % interval (+-1.645 sd) holds the
    true angle; None when none has an sd (the methods other than the default)."""
    with_sd = [r for r in records if "angle_sd_deg" in r]
    if not with_sd:
        return None
    z90 = planner_bench.Z90
    return float(np.mean([r["angle_error_deg"] <= z90 * r["angle_sd_deg"] for r in with_sd]))


def default_method(planner: str) -> str:
    """The method `planner` uses when none is named (its module's DEFAULT_METHOD)."""
    function = load_planner(planner)
    return getattr(sys.modules[function.__module__], "DEFAULT_METHOD", "bundle")


def evaluate_targets(rows: list[dict[str, Any]], default: str) -> list[dict[str, Any]]:
    """The real-data targets for the `default` method: PASS / FAIL / n/a."""
    out: list[dict[str, Any]] = []

    def add(name: str, ok: bool | None, value: str) -> None:
        status = {True: "PASS", False: "FAIL", None: "n/a"}[ok]
        out.append({"target": name, "status": status, "value": value})

    def row(dataset: str, extra: int, method: str) -> dict[str, Any] | None:
        for r in rows:
            if (r["dataset"], r["extra_poses"], r["method"]) == (dataset, extra, method):
                return r
        return None

    def angle(r: dict[str, Any] | None, key: str) -> float:
        value = None if r is None else r["angle_error_deg"][key]
        return np.inf if value is None else value

    for dataset, extra in dict.fromkeys((r["dataset"], r["extra_poses"]) for r in rows):
        mine = row(dataset, extra, default)
        others = {
            r["method"]: angle(r, "median")
            for r in rows
            if (r["dataset"], r["extra_poses"]) == (dataset, extra) and r["method"] != default
        }
        if mine is None or not others:
            continue
        best = min(others, key=others.get)
        add(
            f"{dataset}, {extra} extra poses: the default ({default}) has the lowest median "
            "angle error",
            bool(angle(mine, "median") <= others[best]),
            f"{default} {angle(mine, 'median'):.3g} deg, best other {best} {others[best]:.3g} deg",
        )
    r = row("chessboard", 0, default)
    if r is not None:
        add(
            "chessboard, 0 extra poses: no plan without an error or a warning",
            r["silent"] == 0,
            f"{r['silent']} of {r['cases']} silent",
        )
    r = row("chessboard", 6, default)
    if r is not None:
        med, top = angle(r, "median"), angle(r, "max")
        add(
            "chessboard, 6 extra poses: median <= 1 deg, max <= 3 deg, no failures",
            bool(med <= 1 and top <= 3 and r["failures"] == 0),
            f"median {med:.3g}, max {top:.3g} deg, {r['failures']} failures",
        )
    for extra in (0, 6):
        r = row("chessboard", extra, default)
        if r is not None:
            add(
                f"chessboard, {extra} extra poses: every plan > {BAD_ANGLE_DEG:g} deg off warns",
                r["silent_bad"] == 0,
                f"{r['silent_bad']} silent plans > {BAD_ANGLE_DEG:g} deg",
            )
    r = row("turntable", 0, default)
    if r is not None:
        med, p90, top = angle(r, "median"), angle(r, "p90"), angle(r, "max")
        add(
            "turntable: median <= 0.35 deg, p90 <= 1 deg, max <= 3 deg",
            bool(med <= 0.35 and p90 <= 1 and top <= 3),
            f"{med:.3g} / {p90:.3g} / {top:.3g} deg, {r['failures']} failures",
        )
    return out


def _number(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def format_table(rows: list[dict[str, Any]]) -> str:
    """Plain-text table, one line per summary row."""
    head = (
        "dataset",
        "extra",
        "method",
        "n",
        "raised",
        "crash",
        "warned",
        "silent",
        "silent>3",
        "dθ med",
        "dθ p90",
        "dθ max",
        "px med",
        "px p90",
        "cover90",
        "ms med",
    )
    lines = [
        (
            r["dataset"],
            str(r["extra_poses"]),
            r["method"],
            str(r["cases"]),
            str(r["raised"]),
            str(r["crashed"]),
            str(r["warned"]),
            str(r["silent"]),
            str(r["silent_bad"]),
            _number(r["angle_error_deg"]["median"]),
            _number(r["angle_error_deg"]["p90"]),
            _number(r["angle_error_deg"]["max"]),
            _number(r["view_error_px"]["median"]),
            _number(r["view_error_px"]["p90"]),
            _number(r["angle_coverage_90"], 2),
            _number(r["latency_ms_median"]),
        )
        for r in rows
    ]
    widths = [
        max(len(h), *(len(line[i]) for line in lines)) if lines else len(h)
        for i, h in enumerate(head)
    ]

    def join(cells: Sequence[str]) -> str:
        return "  ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True))

    text = [join(head), join(["-" * w for w in widths])]
    previous = None
    for line in lines:
        if previous is not None and line[:2] != previous:
            text.append("")
        text.append(join(line))
        previous = line[:2]
    return "\n".join(text)


# --------------------------------------------------------------------------- main


def run_jobs(jobs: list[dict[str, Any]], processes: int) -> list[dict[str, Any]]:
    """The records of every job, in `processes` spawned processes (1: in this one)."""
    records: list[dict[str, Any]] = []
    with tqdm(total=len(jobs), desc="cases", unit="case", file=sys.stderr) as bar:
        if processes == 1:
            for job in jobs:
                records.extend(run_job(job))
                bar.update()
        else:
            with multiprocessing.get_context("spawn").Pool(processes) as pool:
                for job_records in pool.imap(run_job, jobs, chunksize=1):
                    records.extend(job_records)
                    bar.update()
    return records


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument(
        "--datasets",
        nargs="+",
        choices=DEFAULT_DATASETS,
        help="default: both; the turntable is left out (with a note) when its files are absent",
    )
    p.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS))
    p.add_argument(
        "--extra-poses",
        nargs="+",
        type=int,
        default=[0, 6],
        help="chessboard: extra poses given to the planner (0 6)",
    )
    p.add_argument("--views", type=int, default=6, help="n, the number of view steps (6)")
    p.add_argument(
        "--chessboard",
        type=Path,
        default=real_data.CHESSBOARD_CORNERS,
        help="the chessboard corner file (JSON)",
    )
    p.add_argument(
        "--turntable", type=Path, default=DEFAULT_TURNTABLE, help="the turntable sequence's folder"
    )
    p.add_argument(
        "--turntable-points",
        type=int,
        default=real_data.TURNTABLE_MAX_POINTS,
        help="at most this many gripper tracks per window (40; 0: all)",
    )
    p.add_argument(
        "--turntable-selection",
        choices=real_data.TURNTABLE_SELECTIONS,
        default="spread",
        help="which tracks when there are more: spread over the track numbers, first, last",
    )
    p.add_argument(
        "--turntable-between",
        action="store_true",
        help="also plan each window with its intermediate turns as extra poses",
    )
    p.add_argument(
        "--quick", action="store_true", help=f"every {QUICK_STRIDE}th pair / window only"
    )
    p.add_argument("--jobs", type=int, default=1, help="worker processes (1 BLAS thread each)")
    p.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON output path")
    p.add_argument(
        "--planner",
        default="drake_ibvs.geometry:plan_trajectory",
        help="module:function with plan_trajectory's signature",
    )
    args = p.parse_args(argv)
    if min(args.extra_poses) < 0 or max(args.extra_poses) > 11 or args.jobs < 1 or args.views < 1:
        p.error("--extra-poses in 0..11, --jobs >= 1, --views >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return run(parse_args(argv))
    except DrakeIbvsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


def run(args: argparse.Namespace) -> int:
    """Measure every case of `args`, write the JSON and print the table."""
    common = {
        "planner": args.planner,
        "methods": args.methods,
        "views": args.views,
        "extra_poses": args.extra_poses,
        "max_points": args.turntable_points,
        "selection": args.turntable_selection,
        "between": args.turntable_between,
    }
    skipped = {}
    if args.datasets is None:
        args.datasets = list(DEFAULT_DATASETS)
        try:
            real_data.load_turntable(args.turntable)
        except DrakeIbvsError as error:
            args.datasets.remove("turntable")
            skipped["turntable"] = str(error)
            print(f"turntable left out: {error}", file=sys.stderr)
    jobs: list[dict[str, Any]] = []
    if "chessboard" in args.datasets:
        jobs += [{**common, **job} for job in chessboard_cases(args.chessboard, args.quick)]
    if "turntable" in args.datasets:
        jobs += [{**common, **job} for job in turntable_cases(args.turntable, args.quick)]
    t0 = time.perf_counter()
    records = run_jobs(jobs, args.jobs)
    wall = time.perf_counter() - t0
    rows = summarise(records)
    default = default_method(args.planner)
    targets = evaluate_targets(rows, default)
    document = {
        "benchmark": "real_data",
        "config": {
            "datasets": args.datasets,
            "methods": args.methods,
            "extra_poses": args.extra_poses,
            "views": args.views,
            "quick": args.quick,
            "planner": args.planner,
            "jobs": args.jobs,
            "min_rotation_deg": MIN_ROTATION_DEG,
            "bad_angle_deg": BAD_ANGLE_DEG,
            "chessboard_gripper_cells": real_data.CHESSBOARD_GRIPPER_CELLS,
            "turntable": {
                "steps": real_data.TURNTABLE_STEPS,
                "stride": real_data.TURNTABLE_STRIDE,
                "min_points": real_data.TURNTABLE_MIN_POINTS,
                "max_points": args.turntable_points,
                "selection": args.turntable_selection,
                "between": args.turntable_between,
            },
        },
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
        },
        "wall_time_s": wall,
        "skipped": skipped,
        "summary": rows,
        "default_method": default,
        "targets": targets,
        "records": records,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    temporary = args.output.with_suffix(args.output.suffix + ".tmp")
    temporary.write_text(
        json.dumps(planner_bench._clean(document), indent=1, allow_nan=False) + "\n"
    )
    temporary.replace(args.output)
    print(format_table(rows))
    print(f"\ntargets (default method {default}):")
    for t in targets:
        print(f"  [{t['status']:>4}] {t['target']}: {t['value']}")
    print(f"\n{len(jobs)} cases in {wall:.1f} s (jobs={args.jobs}); wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
