"""Runs per minute of ``drake-ibvs compare`` on one worker, two, and a two-worker Dask cluster.

Usage::

    python benchmarks/cluster.py                       # random-0:20 x planned+broyden, direct+true
    python benchmarks/cluster.py --tasks 10 --repeats 2 --duration 5

Each way of running (``--jobs 1``, ``--jobs 2``, ``--scheduler local --jobs 2``) runs the same
comparison as ``drake-ibvs compare random-0:N --controllers planned+broyden direct+true
--output-dir DIR [options]``, in a fresh process of its own (nothing warm from the one
before), the ways alternating within each repeat so that they share the machine's load alike.
Timed: the whole command (Python start, imports, the task loads, starting the workers or the
cluster, the runs, the report) and ``compare`` alone (the workers or the cluster started, the
runs). Then the runs.jsonl of every way are compared, wall times aside: the same runs, the same
results. Writes ``results/cluster.json``; benchmarks/README.md ("cluster.py") has the results.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "cluster.json"
WAYS = {
    "jobs-1": ["--jobs", "1"],
    "jobs-2": ["--jobs", "2"],
    "dask-local-2": ["--scheduler", "local", "--jobs", "2"],
}
CONTROLLERS = ["planned+broyden", "direct+true"]


def _timed_compare(argv: list[str]) -> None:
    """In the child: run the command, print how long ``compare`` took (the last line)."""
    import drake_ibvs.batch as batch
    from drake_ibvs.cli import main

    inner = batch.compare
    spent = []

    def timed(*args, **kwargs):
        started = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - started)

    batch.compare = timed
    code = main(argv)
    print(json.dumps({"compare_s": spent[0] if spent else None, "exit": code}))


def _without_wall_time(path: Path) -> list[dict]:
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    for row in rows:
        if "summary" in row:
            row["summary"].pop("wall_time_s")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=20, help="tasks random-0 .. N-1")
    parser.add_argument("--repeats", type=int, default=1, help="rounds of the three ways")
    parser.add_argument("--duration", type=float, default=None, help="--duration of each run")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    parser.add_argument("--child", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        _timed_compare(args.child)
        return 0

    tasks = f"random-0:{args.tasks}"
    runs = args.tasks * len(CONTROLLERS)
    options = [] if args.duration is None else ["--duration", str(args.duration)]
    measurements = {name: [] for name in WAYS}
    contents = {}
    with tempfile.TemporaryDirectory() as scratch:
        for repeat in range(args.repeats):
            for name, way in WAYS.items():
                directory = Path(scratch) / f"{name}-{repeat}"
                command = ["compare", tasks, "--controllers", *CONTROLLERS, *options, *way]
                command += ["--output-dir", str(directory)]
                started = time.perf_counter()
                done = subprocess.run(
                    [sys.executable, __file__, "--child", *command],
                    capture_output=True,
                    text=True,
                    check=False,
                )
                total = time.perf_counter() - started
                if done.returncode != 0:
                    print(done.stderr, file=sys.stderr)
                    return 1
                inner = json.loads(done.stdout.strip().splitlines()[-1])
                measurements[name].append(
                    {
                        "command_s": total,
                        "compare_s": inner["compare_s"],
                        "runs_per_minute_command": 60.0 * runs / total,
                        "runs_per_minute_compare": 60.0 * runs / inner["compare_s"],
                        "load_average_after": list(os.getloadavg()),
                    }
                )
                contents[(name, repeat)] = _without_wall_time(directory / "runs.jsonl")
                print(
                    f"{name:13} repeat {repeat}: command {total:6.1f} s, compare "
                    f"{inner['compare_s']:6.1f} s ({60.0 * runs / inner['compare_s']:5.1f} "
                    "runs/min)",
                    file=sys.stderr,
                    flush=True,
                )
    reference = contents[("jobs-1", 0)]
    identical = {f"{name} repeat {r}": rows == reference for (name, r), rows in contents.items()}
    best = {name: min(m["compare_s"] for m in ms) for name, ms in measurements.items()}
    best_command = {name: min(m["command_s"] for m in ms) for name, ms in measurements.items()}
    result = {
        "config": {
            "tasks": tasks,
            "controllers": CONTROLLERS,
            "duration": args.duration,
            "repeats": args.repeats,
            "runs": runs,
        },
        "environment": {
            "python": platform.python_version(),
            "drake": version("drake"),
            "distributed": version("distributed"),
            "cpus": os.cpu_count(),
        },
        "measurements": measurements,
        "best_compare_s": best,
        "best_command_s": best_command,
        "dask_overhead_vs_pool_s": {
            "compare": best["dask-local-2"] - best["jobs-2"],
            "command": best_command["dask-local-2"] - best_command["jobs-2"],
        },
        "identical_runs_apart_from_wall_time": identical,
        "outcomes": [
            {"task": r["task"], "controller": r["controller"], "error": r.get("error")}
            | {k: r["summary"][k] for k in ("converged", "fov_exit")}
            if "summary" in r
            else {"task": r["task"], "controller": r["controller"], "error": r.get("error")}
            for r in reference
        ],
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    for name in WAYS:
        print(
            f"{name:13} best compare {best[name]:6.1f} s = {60.0 * runs / best[name]:5.1f} "
            f"runs/min; command {best_command[name]:6.1f} s",
        )
    print(f"identical apart from wall times: {all(identical.values())}")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
