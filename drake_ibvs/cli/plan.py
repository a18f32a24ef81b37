"""``drake-ibvs plan INPUT.json [-o OUTPUT.json]``: the planner on a JSON file (README)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_ibvs.plan_io import plan_from_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", help="input JSON (initial, goal, calibration, ...)")
    parser.add_argument("-o", "--output", help="write the plan here instead of stdout")


def run(args: argparse.Namespace) -> int:
    result, document = plan_from_file(args.input)
    text = json.dumps(document, indent=1)
    if args.output is None:
        print(text)
    else:
        Path(args.output).write_text(text + "\n")
    views, _, points, _ = result.views.shape
    angle, sd = np.rad2deg([result.rotation_angle, result.rotation_angle_sd])
    print(
        f"planned {views - 1} steps of {points} points with {result.method!r}: rotation "
        f"{angle:.1f} +- {sd:.1f} deg ({result.kind}), motion RMS "
        f"{result.reprojection_rms_px:.3f} px, epipolar RMS {result.epipolar_rms_px:.3f} px",
        file=sys.stderr,
    )
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return 0
