"""``drake-ibvs compare TASK [TASK ...] [options]``: its arguments and runner.

Prints the tally of :func:`drake_ibvs.batch.summarize` as a table on stdout (and, with
``--json``, writes the runs and the tally); a user error prints ``drake-ibvs compare: error:
...`` to stderr and returns 2, without a traceback. With ``--output-dir`` each run goes to
``runs.jsonl`` as it finishes, and ``--resume`` finishes a comparison stopped early; Ctrl-C
stops it cleanly and returns 130.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.config import FEATURE_SOURCES, RENDERERS

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``compare`` sub-command's arguments to ``parser``."""
    from drake_ibvs.batch import CONTROLLERS, JOINT_ERROR_TARGET, RUNS_FILE

    parser.add_argument(
        "tasks",
        nargs="+",
        metavar="TASK",
        help="built-in scenario (paper-case1, paper-case2), random task random-N, a range "
        "random-A:B (tasks A .. B-1) or a scenario YAML path",
    )
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=["planned+broyden", "direct+true"],
        metavar="REF+J",
        help="reference+jacobian pairs, e.g. " + " ".join(CONTROLLERS) + " (default: "
        "planned+broyden direct+true, the paper's method against plain IBVS with the exact J)",
    )
    parser.add_argument(
        "--seeds",
        nargs="+",
        type=int,
        default=None,
        metavar="SEED",
        help="noise seeds, each run on every task (default: each task's own)",
    )
    parser.add_argument(
        "--features",
        choices=FEATURE_SOURCES,
        default=None,
        help="feature source (default: each task's)",
    )
    parser.add_argument(
        "--renderer",
        choices=RENDERERS,
        default=None,
        help="render engine of rendered features (default: each task's)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated time limit of every run (s) (default: each task's)",
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=None,
        metavar="PX",
        help="uniform pixel noise bound of projected features (default: each task's)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="worker processes, or the workers of --scheduler local (default 1)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on the Dask cluster of this scheduler (e.g. tcp://10.0.0.5:8786), or "
        "'local' for a LocalCluster of --jobs workers on this machine; needs "
        "pip install 'drake-ibvs[cluster]' (default: local worker processes)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help=f"finish the comparison in --output-dir: skip the runs in its {RUNS_FILE} and do "
        "the rest (the options must be the same)",
    )
    parser.add_argument(
        "--joint-error-target",
        type=float,
        default=JOINT_ERROR_TARGET,
        metavar="RAD",
        help=f"final joint error counted as on target (default {JOINT_ERROR_TARGET:g} rad)",
    )
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"write each run to {RUNS_FILE} as it finishes, then compare.json, outcomes.png "
        "and the error distributions (joint_error.png, tool_error.png, path_deviation.png) "
        "here",
    )
    parser.add_argument(
        "--json",
        type=Path,
        default=None,
        metavar="PATH",
        help="write the runs and the tally here",
    )


def run(args: argparse.Namespace) -> int:
    """Run the sub-command; returns the exit status (0, or 2 for a user error)."""
    from drake_ibvs.batch import ComparisonInterrupted

    try:
        return _run(args)
    except DrakeIbvsError as error:
        print(f"drake-ibvs compare: error: {error}", file=sys.stderr)
        return 2
    except ComparisonInterrupted as stop:
        where = (
            f"recorded in {stop.runs_file}; run the same command with --resume to do the rest"
            if stop.runs_file is not None
            else "not recorded (no --output-dir)"
        )
        print(
            f"drake-ibvs compare: interrupted: {stop.recorded} of {stop.total} runs done, {where}.",
            file=sys.stderr,
        )
        return 130
    except KeyboardInterrupt:  # before the first run
        print("drake-ibvs compare: interrupted before the first run.", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace) -> int:
    from drake_ibvs.batch import RUNS_FILE, compare, format_table, summarize, write_report
    from drake_ibvs.diagram.tasks import task_names

    if not args.joint_error_target > 0:
        raise DrakeIbvsError(
            f"--joint-error-target must be > 0 rad, got {args.joint_error_target}."
        )
    if args.resume and args.output_dir is None:
        raise DrakeIbvsError(f"--resume needs the --output-dir that holds {RUNS_FILE}.")
    tasks = list(dict.fromkeys(task_names(args.tasks)))  # each task, controller once
    args.controllers = list(dict.fromkeys(args.controllers))
    for option, path in (("--json", args.json), ("--output-dir", args.output_dir)):
        if path is None:  # a bad path fails now, not after the runs
            continue
        try:
            if option == "--json":
                path.parent.mkdir(parents=True, exist_ok=True)
                path.touch()
            else:
                path.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise DrakeIbvsError(f"cannot write {option} {path}: {error}") from error
    rows = compare(
        tasks,
        args.controllers,
        args.seeds,
        features=args.features,
        renderer=args.renderer,
        duration=args.duration,
        noise_px=args.noise,
        jobs=args.jobs,
        scheduler=args.scheduler,
        runs_file=None if args.output_dir is None else args.output_dir / RUNS_FILE,
        resume=args.resume,
        progress=True,
    )
    summary = summarize(rows, args.controllers, args.joint_error_target)
    print(format_table(summary, args.joint_error_target))
    failures: dict[str, list[dict]] = {}
    for row in rows:
        if "error" in row:
            failures.setdefault(row["error"], []).append(row)
    for message, failed in failures.items():  # each reason once, with the runs it stopped
        first = failed[0]
        where = f"{first['task']} seed {first['seed']} {first['controller']}"
        more = f" and {len(failed) - 1} more runs" if len(failed) > 1 else ""
        print(f"{where}{more}: error: {message}", file=sys.stderr)
    if args.json is not None:
        document = {
            "tasks": tasks,
            "controllers": args.controllers,
            "seeds": args.seeds,
            "summary": summary,
            "runs": rows,
        }
        try:
            args.json.write_text(json.dumps(document, indent=1) + "\n")
        except OSError as error:
            raise DrakeIbvsError(f"cannot write --json {args.json}: {error}") from error
    if args.output_dir is not None:
        write_report(args.output_dir, rows, args.controllers, args.joint_error_target)
        print(f"report in {args.output_dir}", file=sys.stderr)
    return 0
