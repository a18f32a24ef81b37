"""The ``drake-ibvs`` command line: ``plan`` (the planner on JSON), ``simulate`` and
``compare``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_ibvs import __version__
from drake_ibvs.geometry.errors import DrakeIbvsError


def _plan(args: argparse.Namespace) -> int:
    from drake_ibvs.plan_io import plan_from_file

    result, document = plan_from_file(args.input)
    text = json.dumps(document, indent=1)
    if args.output is None:
        print(text)
    else:
        Path(args.output).write_text(text + "\n")
    views, _, points, _ = result.views.shape
    print(
        f"planned {views - 1} steps of {points} points with {result.method!r}: rotation "
        f"{np.rad2deg(result.rotation_angle):.1f} deg ({result.kind}), motion RMS "
        f"{result.reprojection_rms_px:.3f} px, epipolar RMS {result.epipolar_rms_px:.3f} px",
        file=sys.stderr,
    )
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def _add_plan(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "plan",
        help="plan straight-path image trajectories from two stereo views (JSON in, JSON out)",
        description="Plan the image trajectories of a gripper moving on a straight 3-D path "
        "from stereo views now and at the goal (Park & Chung 2003). The input and output "
        "formats are documented in the README.",
    )
    parser.add_argument("input", help="input JSON (initial, goal, calibration, ...)")
    parser.add_argument("-o", "--output", help="write the plan here instead of stdout")
    parser.set_defaults(run=_plan)


def _add_simulate(subparsers: argparse._SubParsersAction) -> None:
    try:
        from drake_ibvs.diagram import simulate_command
    except ModuleNotFoundError as error:  # only a missing command module is tolerated
        if error.name != "drake_ibvs.diagram.simulate_command":
            raise
        return
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a servoing scenario as a Drake diagram",
        description="Simulate a visual-servoing scenario (built-in name or YAML path).",
    )
    simulate_command.add_arguments(parser)
    parser.set_defaults(run=simulate_command.run)


def _add_compare(subparsers: argparse._SubParsersAction) -> None:
    from drake_ibvs.diagram import compare_command

    parser = subparsers.add_parser(
        "compare",
        help="compare servo controllers on many tasks (a tally per controller)",
        description="Run each controller (reference+jacobian) on each task and noise seed, "
        "and tally how often it converged in view, left the image and met the joint-error "
        "target.",
    )
    compare_command.add_arguments(parser)
    parser.set_defaults(run=compare_command.run)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-ibvs",
        description="Image-based visual servoing under large pose discrepancy with an "
        "uncalibrated stereo rig (Park & Chung, IEEE T-RA 2003).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True)
    _add_plan(subparsers)
    _add_simulate(subparsers)
    _add_compare(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input, with a message on stderr)."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except DrakeIbvsError as error:
        print(f"drake-ibvs {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
