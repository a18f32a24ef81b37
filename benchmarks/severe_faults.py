"""Severe faults on paper-case1: how each run ends, its status and reason (benchmarks/README.md,
"severe_faults.py").

    python benchmarks/severe_faults.py            # the cases below, one after the other

The cases: 4 of 5 LEDs gone for 3 s (40 % of the way along the plan, both cameras); a goal
beyond the joint limits (joint 5 at 114.6 deg, refused before the run); a goal inside the
arm's limits but within the margin the servo keeps from them (joint 3, with
``controller.respect_joint_limits`` and a 0.4 rad margin); a goal at the wrist singularity
(q5 = 0), with the estimated J (Broyden, RLS) and with the exact one, damped (the scenario's
1 px/rad) and not. Per case: the status, the
reason, the final image and joint errors, the fastest joint once the servo runs (rad/s, over
one camera period), the simulated and the wall time. JSON in
benchmarks/results/severe_faults.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "severe_faults.json"
CASE1_GOAL = [-0.3770, 0.0628, 0.4398, 0.7540, 0.8168, -0.5027]


def _goal(q5: float) -> list[float]:
    return CASE1_GOAL[:4] + [q5] + CASE1_GOAL[5:]


#: name -> overrides of paper-case1.
CASES: dict[str, dict[str, Any]] = {
    "4 of 5 LEDs gone for 3 s": {
        "jacobian": "broyden",
        "faults": [{"kind": "dropout", "count": 4, "duration": 3.0, "start_fraction": 0.4}],
    },
    "goal beyond the joint limits": {"jacobian": "broyden", "goal_q": _goal(2.0)},
    "goal within the servo's joint-limit margin": {
        "jacobian": "broyden",
        "controller": {"respect_joint_limits": True, "joint_limit_margin": 0.4},
    },
    "goal at the wrist singularity, broyden": {"jacobian": "broyden", "goal_q": _goal(0.0)},
    "goal at the wrist singularity, rls": {"jacobian": "rls", "goal_q": _goal(0.0)},
    "goal at the wrist singularity, exact J": {"jacobian": "true", "goal_q": _goal(0.0)},
    "goal at the wrist singularity, exact J, undamped, 15 s": {
        "jacobian": "true",
        "goal_q": _goal(0.0),
        "controller": {"damping": 0.0},
        "simulation": {"duration": 15.0},
    },
}


def run_case(name: str) -> dict[str, Any]:
    """One run of paper-case1 with the case's overrides: its row (a refusal is a row too)."""
    from drake_ibvs.diagram.simulate import simulate
    from drake_ibvs.errors import DrakeIbvsError

    row: dict[str, Any] = {"case": name, "overrides": CASES[name]}
    start = time.perf_counter()
    try:
        summary = simulate("paper-case1", overrides=CASES[name])
    except DrakeIbvsError as error:
        row.update(status="refused", reason=str(error))
        return row
    row.update(summary.to_dict())
    row["total_wall_time_s"] = time.perf_counter() - start
    row["final_tool_position_error_mm"] = summary.details["final_tool_position_error_mm"]
    logs = summary.logs
    if logs.servo_start is not None:  # the fastest joint over a period, once the servo runs
        speeds = np.abs(np.diff(logs.q, axis=0)) / np.diff(logs.times)[:, None]
        row["max_servo_joint_speed_rad_s"] = float(
            np.max(speeds[logs.times[1:] > logs.servo_start + 0.2])
        )
    return row


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| case | status | image error (px) | joint error (rad) | fastest joint (rad/s) "
        "| sim time (s) | reason |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        numbers = (
            ("-", "-", "-", "-")
            if row["status"] == "refused"
            else (
                f"{row['final_image_error_px']:.2f}",
                f"{row['final_joint_error_rad']:.3f}",
                f"{row.get('max_servo_joint_speed_rad_s', float('nan')):.2f}",
                f"{row['sim_time_s']:.1f}",
            )
        )
        cells = [row["case"], row["status"], *numbers, row["reason"]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    wall = time.perf_counter()
    rows = []
    for name in args.cases:
        rows.append(run_case(name))
        print(f"{name}: {rows[-1]['status']}", file=sys.stderr)
    result = {
        "config": {"scenario": "paper-case1", "cases": args.cases},
        "environment": {"python": platform.python_version(), "machine": platform.machine()},
        "wall_time_s": time.perf_counter() - wall,
        "runs": rows,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(format_table(rows))
    print(f"{len(rows)} runs in {result['wall_time_s']:.0f} s -> {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
