"""The planner's cost in CPU instructions, against another revision of the code.

Wall time on a shared machine moves by a factor of two from one minute to the next, so a
latency target set on one machine cannot be checked on another by timing alone. This
counts the instructions of the default method's plans instead (``valgrind
--tool=callgrind``, the same count on every run of the same code and inputs): the tasks of
``planner.py`` (``--tasks``, ``--noise``, ``--extra-poses``), planned by this checkout and
by each ``--against`` revision (a temporary ``git worktree``). Each code is run twice under
valgrind, without and with the plans, and the difference over the number of plans is its
count per plan; the ratio to a revision whose latency was measured turns that latency into
this code's on the same machine.

    python benchmarks/plan_instructions.py --against 253eeb8   # the code that met 100 ms

Needs valgrind (Debian: ``apt-get install valgrind``); about a minute per code and plan set.
Writes results/plan_instructions.json and prints the counts.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "plan_instructions.json"

#: Run inside valgrind from the code tree's root: make the tasks, then plan them `plans`
#: times (0: only the set-up, whose count is subtracted).
_CHILD = """
import os, sys
for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[name] = "1"
sys.path[:0] = [os.getcwd(), os.path.join(os.getcwd(), "benchmarks")]
import planner as bench
from drake_ibvs.geometry import plan_trajectory
tasks, noise, extra, plans = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
arguments = []
for index in range(tasks):
    task = bench.make_task(0, index, extra)
    images = bench.measure_task(task, 0, index, noise)
    arguments.append(images.plan_arguments(6, task.knot_index))
for _ in range(plans):
    for argument in arguments:
        try:
            plan_trajectory(**argument, method="bundle")
        except Exception:
            pass
"""


def instructions(tree: Path, tasks: int, noise: str, extra: int, plans: int) -> int:
    """The instructions valgrind counts for the child run in the code `tree`."""
    command = [
        "valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
        sys.executable, "-c", _CHILD, str(tasks), noise, str(extra), str(plans),
    ]  # fmt: skip
    run = subprocess.run(command, cwd=tree, capture_output=True, text=True, check=False)
    found = re.search(r"Collected\s*:\s*(\d+)", run.stderr)
    if run.returncode != 0 or found is None:
        raise SystemExit(f"valgrind failed in {tree}:\n{run.stderr[-2000:]}")
    return int(found.group(1))


def per_plan(tree: Path, tasks: int, noise: str, extra: int) -> float:
    """Instructions per plan (the plans' count less the set-up's, over the plans)."""
    setup = instructions(tree, tasks, noise, extra, 0)
    return (instructions(tree, tasks, noise, extra, 1) - setup) / tasks


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", nargs="*", default=[], help="git revisions to compare with")
    p.add_argument("--tasks", type=int, default=12, help="tasks of planner.py (12)")
    p.add_argument("--noise", default="1", help="noise label of planner.py (1)")
    p.add_argument("--extra-poses", type=int, default=0, help="extra poses (0)")
    p.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.tasks < 1:
        raise SystemExit("--tasks must be at least 1")
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind is not installed (Debian: apt-get install valgrind)")
    counts = {"this checkout": per_plan(REPOSITORY, args.tasks, args.noise, args.extra_poses)}
    for revision in args.against:
        with tempfile.TemporaryDirectory() as folder:
            tree = Path(folder) / "tree"
            added = subprocess.run(
                ["git", "worktree", "add", "--detach", str(tree), revision],
                cwd=REPOSITORY, capture_output=True, text=True, check=False,
            )  # fmt: skip
            if added.returncode != 0:
                raise SystemExit(f"no revision {revision!r}: {added.stderr.strip()}")
            try:
                counts[revision] = per_plan(tree, args.tasks, args.noise, args.extra_poses)
            finally:
                subprocess.run(
                    ["git", "worktree", "remove", "--force", str(tree)],
                    cwd=REPOSITORY, capture_output=True, check=False,
                )  # fmt: skip
    mine = counts["this checkout"]
    for name, count in counts.items():
        print(f"{name:>16}: {count / 1e9:.4f} G instructions per plan, ratio {mine / count:.3f}")
    result = {
        "benchmark": "plan_instructions",
        "config": vars(args) | {"output": str(args.output)},
        "environment": {"python": platform.python_version(), "machine": platform.machine()},
        "instructions_per_plan": counts,
        "ratio_to": {name: mine / count for name, count in counts.items()},
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
