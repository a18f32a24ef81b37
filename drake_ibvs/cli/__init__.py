"""The ``drake-ibvs`` command line: ``plan`` (the planner on JSON), ``simulate``, ``compare``
and ``reproduce``; one module per sub-command, each with ``add_arguments`` and ``run``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from drake_ibvs import __version__
from drake_ibvs.cli import compare, plan, reproduce, simulate
from drake_ibvs.errors import DrakeIbvsError

_COMMANDS = (
    (
        "plan",
        plan,
        "plan straight-path image trajectories from two stereo views (JSON in, JSON out)",
        "Plan the image trajectories of a gripper moving on a straight 3-D path from stereo "
        "views now and at the goal (Park & Chung 2003). The input and output formats are "
        "documented in the README.",
    ),
    (
        "simulate",
        simulate,
        "simulate a servoing scenario as a Drake diagram",
        "Simulate a visual-servoing scenario (built-in name or YAML path).",
    ),
    (
        "compare",
        compare,
        "compare servo controllers on many tasks (a tally per controller)",
        "Run each controller (reference+jacobian) on each task and noise seed, and tally how "
        "often it converged in view, left the image and met the joint-error target.",
    ),
    (
        "reproduce",
        reproduce,
        "the paper's figures and tables and a Monte-Carlo comparison, as one report",
        "Run the paper's two cases, measure its Tables I and II and compare controllers on "
        "random tasks; write REPORT.md, report.json and the figures to --output-dir.",
    ),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-ibvs",
        description="Image-based visual servoing under large pose discrepancy with an "
        "uncalibrated stereo rig (Park & Chung, IEEE T-RA 2003).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name, module, help_text, description in _COMMANDS:
        sub = subparsers.add_parser(name, help=help_text, description=description)
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input, with a message on stderr)."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except DrakeIbvsError as error:
        print(f"drake-ibvs {args.command}: error: {error}", file=sys.stderr)
        return 2
