"""Degenerate configurations: does the planner refuse or warn where the plan is undetermined?

Measures, with the default method:

- the real stereo chessboard (tests/data/stereo_chessboard_corners.json): six board corners
  as the gripper, pose i -> pose j for the pairs i < j turning >= 20 deg (truth from OpenCV's
  calibration, for the selection and the errors only), two poses: planned without a word,
  with a warning, or refused;
- turns of 175-180 deg and of exactly 180 deg at +-1 px and +-3 px: plans > 10 px off with no
  warning (at exactly 180 deg against either way round, see :func:`half_turns`);
- a goal equal to the initial pose at +-3 px, and nearly coplanar grippers at +-1 px.

    python benchmarks/degeneracy.py [--tasks 30] [--only turns_175_180_deg turns_180_deg]

Writes results/degeneracy.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_chessboard import CORNERS, PATTERN, SQUARE  # noqa: E402
from test_planner_degeneracy import _flattened  # noqa: E402

from drake_ibvs.geometry import DrakeIbvsError, plan_trajectory  # noqa: E402
from drake_ibvs.testing.synthetic_tasks import random_task  # noqa: E402

#: Two choices of six corners of the 9 x 6 board: a compact 3 x 2 block in the middle and
#: six spread over the whole board (where the lens distortion bends the board most).
SIX_CORNERS = {"compact": [21, 22, 23, 30, 31, 32], "spread": [0, 8, 45, 53, 22, 30]}
FAIL_PX = 10.0
#: The configurations measured, by their JSON key (``--only``).
CONFIGURATIONS = (
    "chessboard_two_poses",
    "turns_175_180_deg",
    "turns_180_deg",
    "turns_175_180_deg_3px",
    "turns_180_deg_3px",
    "goal_equals_initial_3px",
    "within_0mm_of_a_plane",
    "within_2mm_of_a_plane",
)


def _outcome(call) -> tuple[str, object]:
    try:
        result = call()
    except DrakeIbvsError as error:
        return "refused", str(error)
    return ("warned" if result.warnings else "silent"), result


def chessboard(corners: np.ndarray, size: tuple[int, int]) -> dict:
    grid = np.zeros((PATTERN[0] * PATTERN[1], 3), np.float32)
    grid[:, :2] = np.mgrid[: PATTERN[0], : PATTERN[1]].T.reshape(-1, 2) * SQUARE
    left = [c[0].astype(np.float32) for c in corners]
    _, _, _, rvecs, _ = cv2.calibrateCamera([grid] * len(corners), left, size, None, None)
    rotations = [cv2.Rodrigues(r)[0] for r in rvecs]
    pairs = []
    for i in range(len(corners)):
        for j in range(i + 1, len(corners)):
            cosine = (np.trace(rotations[j] @ rotations[i].T) - 1) / 2
            angle = float(np.rad2deg(np.arccos(np.clip(cosine, -1, 1))))
            if angle >= 20:
                pairs.append((i, j, angle))
    out = {}
    for name, six in SIX_CORNERS.items():
        tally = {"silent": 0, "warned": 0, "refused": 0}
        silent_errors = []
        for i, j, angle in pairs:
            others = [k for k in range(len(corners)) if k not in (i, j)]
            calibration = np.concatenate([corners[k] for k in others], axis=1)
            kind, value = _outcome(
                lambda i=i, j=j, c=calibration, six=six: plan_trajectory(
                    corners[i][:, six], corners[j][:, six], calibration=c
                )
            )
            tally[kind] += 1
            if kind == "silent":
                silent_errors.append(abs(float(np.rad2deg(value.rotation_angle)) - angle))
        out[name] = {
            "corners": six,
            "pairs": len(pairs),
            **tally,
            "silent_angle_error_deg_max": max(silent_errors, default=None),
        }
        print(f"chessboard {name}: {len(pairs)} pairs, {tally}", flush=True)
    return out


def half_turns(tasks: int, low: float, high: float, noise_px: float = 1.0) -> dict:
    """Turns of `low`-`high` deg at +-`noise_px`: silent / warned / refused, and plans > 10 px
    off.

    A turn of exactly 180 deg has no sense: about the axis a and about -a it is one motion,
    seen in the same pixels, and both ways round are straight-path plans to the goal
    (docs/design.md §2) that differ in between. There ``*_off`` counts the plans off the
    task's own sense and ``*_off_either_sense`` those off both; below 180 deg the truth is the
    shorter turn, and the two counts are the same measure of it. ``half_turn_warned``: the
    returned plans whose warnings include the half-turn one.
    """
    tally = {"silent": 0, "warned": 0, "refused": 0, "silent_off": 0, "warned_off": 0}
    tally |= {"silent_off_either_sense": 0, "warned_off_either_sense": 0, "half_turn_warned": 0}
    plans = []
    for i in range(tasks):
        task = random_task(np.random.default_rng([7, i]), rotation_deg=(low, high))
        arguments = task.plan_arguments(noise_px, np.random.default_rng([8, i]))
        kind, value = _outcome(lambda a=arguments: plan_trajectory(**a))
        tally[kind] += 1
        record = {"task": i, "true_deg": float(np.rad2deg(task.angle)), "outcome": kind}
        if kind != "refused":
            mode = task.ground_truth_mode()
            error = float(np.linalg.norm(value.views - task.true_views(6, mode), axis=-1).mean())
            senses = [error]
            if task.angle == np.pi:
                other = replace(task, axis=-task.axis).true_views(6, mode)
                senses.append(float(np.linalg.norm(value.views - other, axis=-1).mean()))
            tally[f"{kind}_off"] += error > FAIL_PX
            tally[f"{kind}_off_either_sense"] += min(senses) > FAIL_PX
            record |= {
                "planned_deg": float(np.rad2deg(value.rotation_angle)),
                "sd_deg": float(np.rad2deg(value.rotation_angle_sd)),
                "error_px": error,
                "either_sense_error_px": min(senses),
                "half_turn_warning": any("near a half turn" in w for w in value.warnings),
            }
            tally["half_turn_warned"] += record["half_turn_warning"]
        plans.append(record)
    print(f"turns {low}-{high} deg at +-{noise_px:g} px: {tally}", flush=True)
    return {**tally, "plans": plans}


def no_motion(tasks: int) -> dict:
    tally = {"silent": 0, "warned": 0, "refused": 0}
    for i in range(tasks):
        task = random_task(np.random.default_rng([9, i]))
        task = replace(task, points_goal=task.points_initial, goal=task.initial)
        arguments = task.plan_arguments(3.0, np.random.default_rng([10, i]))
        tally[_outcome(lambda a=arguments: plan_trajectory(**a))[0]] += 1
    print(f"goal = initial at +-3 px: {tally}", flush=True)
    return tally


def nearly_coplanar(tasks: int, height: float) -> dict:
    tally = {"silent": 0, "warned": 0, "refused": 0}
    errors = {"silent": [], "warned": []}
    for i in range(tasks):
        task = _flattened(random_task(np.random.default_rng([11, i])), height, i)
        arguments = task.plan_arguments(1.0, np.random.default_rng([12, i]))
        kind, value = _outcome(lambda a=arguments: plan_trajectory(**a))
        tally[kind] += 1
        if kind != "refused":
            error = abs(float(np.rad2deg(value.rotation_angle - task.angle)))
            errors[kind].append(error)
    summary = {
        **tally,
        **{
            f"{kind}_angle_error_deg_median": float(np.median(e)) if e else None
            for kind, e in errors.items()
        },
    }
    print(f"gripper within {1000 * height:.0f} mm of a plane at +-1 px: {summary}", flush=True)
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=30)
    parser.add_argument(
        "--only",
        nargs="+",
        choices=CONFIGURATIONS,
        default=list(CONFIGURATIONS),
        help="measure only these configurations (default: all)",
    )
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "degeneracy.json"
    )
    args = parser.parse_args()
    document = json.loads(CORNERS.read_text())
    corners, size = np.array(document["corners"]), tuple(document["image_size"])
    runs = {
        "chessboard_two_poses": lambda: chessboard(corners, size),
        "turns_175_180_deg": lambda: half_turns(args.tasks, 175.0, 180.0),
        "turns_180_deg": lambda: half_turns(args.tasks, 180.0, 180.0),
        "turns_175_180_deg_3px": lambda: half_turns(args.tasks, 175.0, 180.0, 3.0),
        "turns_180_deg_3px": lambda: half_turns(args.tasks, 180.0, 180.0, 3.0),
        "goal_equals_initial_3px": lambda: no_motion(args.tasks),
        "within_0mm_of_a_plane": lambda: nearly_coplanar(args.tasks, 0.0),
        "within_2mm_of_a_plane": lambda: nearly_coplanar(args.tasks, 0.002),
    }
    # a partial run (--only) replaces its configurations in an existing file
    result = json.loads(args.output.read_text()) if args.output.exists() else {}
    result |= {name: run() for name, run in runs.items() if name in args.only}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
