"""``drake-ibvs reproduce --output-dir DIR [options]``: the paper's results as one report.

Writes ``REPORT.md``, ``report.json``, the figures and the Monte-Carlo runs to DIR
(:func:`drake_ibvs.report.reproduce`); a user error prints ``drake-ibvs reproduce: error:
...`` to stderr and returns 2, Ctrl-C returns 130 (the Monte-Carlo runs finished are kept:
``--resume`` does the rest).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``reproduce`` sub-command's arguments to ``parser``."""
    from drake_ibvs.batch import RUNS_FILE
    from drake_ibvs.report import DEFAULT_CONTROLLERS, DEFAULT_TASKS

    parser.add_argument(
        "--output-dir",
        type=Path,
        required=True,
        metavar="DIR",
        help="the report's folder: REPORT.md, report.json, figures/ and monte-carlo/",
    )
    parser.add_argument(
        "--tasks",
        type=int,
        default=DEFAULT_TASKS,
        metavar="N",
        help=f"random tasks random-0 .. random-(N-1) of the Monte-Carlo section (default "
        f"{DEFAULT_TASKS}; 0 leaves the section out)",
    )
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=list(DEFAULT_CONTROLLERS),
        metavar="REF+J",
        help="the Monte-Carlo section's controllers (default: "
        + " ".join(DEFAULT_CONTROLLERS)
        + ")",
    )
    parser.add_argument(
        "--jobs", type=int, default=1, help="worker processes of the Monte Carlo (default 1)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the Monte Carlo on this Dask scheduler, or 'local' (as drake-ibvs compare)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help=f"keep the Monte-Carlo runs in DIR/monte-carlo/{RUNS_FILE} and do the rest",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run the sub-command; returns the exit status (0, 2 for a user error, 130 on Ctrl-C)."""
    from drake_ibvs.batch import ComparisonInterrupted
    from drake_ibvs.report import reproduce

    command = shlex.join(["drake-ibvs", "reproduce", *sys.argv[2:]])
    try:
        reproduce(
            args.output_dir,
            tasks=args.tasks,
            controllers=list(dict.fromkeys(args.controllers)),
            jobs=args.jobs,
            scheduler=args.scheduler,
            resume=args.resume,
            progress=not args.quiet,
            command=command,
        )
    except DrakeIbvsError as error:
        print(f"drake-ibvs reproduce: error: {error}", file=sys.stderr)
        return 2
    except ComparisonInterrupted as stop:
        print(
            f"drake-ibvs reproduce: interrupted: {stop.recorded} of {stop.total} Monte-Carlo runs "
            f"done, recorded in {stop.runs_file}; run the same command with --resume to finish.",
            file=sys.stderr,
        )
        return 130
    except KeyboardInterrupt:
        print("drake-ibvs reproduce: interrupted.", file=sys.stderr)
        return 130
    print(f"report in {args.output_dir / 'REPORT.md'}", file=sys.stderr)
    return 0
