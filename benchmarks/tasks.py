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
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from importlib.metadata import version  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from drake_ibvs.batch import CONTROLLERS, compare, format_table, summarize  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "tasks.json"


def _task_description(index: int) -> dict[str, Any]:
    from drake_ibvs.diagram.tasks import random_task

    scenario = random_task(index)
    return {
        "task": scenario.name,
        "description": scenario.description,
        "initial_q": scenario.initial_q,
        "goal_q": scenario.goal_q,
    }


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
    tasks = [f"random-{i}" for i in range(args.tasks)]
    print(f"{len(tasks) * len(args.controllers)} runs ...", file=sys.stderr, flush=True)
    rows = compare(tasks, args.controllers, jobs=args.jobs, progress=True)
    summary = summarize(rows, args.controllers)
    print(format_table(summary))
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
