"""``REPORT.md`` from the report's numbers (:func:`drake_ibvs.report.reproduce`): every number
in the text is read from the dictionary that ``report.json`` holds."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["render_markdown"]

_JOINTS = ("q1", "q2", "q3", "q4", "q5", "q6")


def _number(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    return f"{value:.{digits}g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.1e}"


def _complex(pair: list[float]) -> str:
    real, imag = pair
    if abs(imag) < 5e-5:
        return f"{real:.4f}"
    return f"{real:.4f} {'+' if imag > 0 else '-'} {abs(imag):.4f}i"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _cases(report: dict) -> list[str]:
    out = ["## The paper's two cases (Figs. 7, 8 and 9)", ""]
    out.append(
        "Each case three times, with the scenario's noise seed (U[-3, 3] px, rounded): plain "
        "IBVS (direct reference, exact J) with the image bounds ignored, so that its whole path "
        "shows (panels a), the same with the bounds enforced, and the planned reference with "
        "the Broyden estimate of J (panels b and c). The 300 x 300 frames are drawn; crosses are "
        "the goal image, dots the start."
    )
    for figure, case in zip(("7", "8"), report["cases"].values(), strict=True):
        out += ["", f"### {case['task']} (Fig. {figure})", ""]
        rows = []
        for controller, run in case["runs"].items():
            rows.append(
                [
                    controller,
                    f"`{run['status']}`",
                    run["reason"],
                    _number(run["final_joint_error_rad"]),
                    _number(run["max_path_deviation_mm"]),
                    _number(run["sim_time_s"]),
                ]
            )
        out += _table(
            [
                "run",
                "status",
                "reason",
                "final joint error (rad)",
                "knot-LED deviation (mm)",
                "sim time (s)",
            ],  # fmt: skip
            rows,
        )
        out += ["", f"![Fig. {figure}, {case['task']}]({case['figure']})"]
    out += [
        "",
        "### Fig. 9: the image error of the five points, right image, the planned runs",
        "",
        "The paper shows case 2; case 1 is drawn the same way.",
    ]
    for case in report["cases"].values():
        out += ["", f"![Fig. 9, {case['task']}]({case['point_errors_figure']})"]
    out += ["", "### The final joint angles", ""]
    out.append(
        "At the end of the planned run, next to the goal and to the angles the paper reports "
        "(its text lost the minus signs; each paper value takes its goal's sign)."
    )
    for case in report["cases"].values():
        final = case["final_q"]
        out += ["", f"{case['task']}:", ""]
        rows = [
            [name, *(f"{v:.4f}" for v in final[key])]
            for name, key in (("goal", "goal"), ("paper", "paper"), ("this run", "ours"))
            if final[key]
        ]
        out += _table(["", *_JOINTS], rows)
        out += ["", f"Largest |q - q_goal| of this run: {_number(final['ours_minus_goal_max_rad'])}"
                " rad."]  # fmt: skip
    return out


def _table_i(table: dict) -> list[str]:
    out = ["## Table I: the eigenvalues of H", ""]
    out.append(
        f"{table['task']}'s first image under the paper's noise (±{_number(table['noise_px'])} px,"
        f" rounded), with the {table['exploration_views']} exploration views the run recorded; "
        "H scaled to det H = 1. The ideal is {1, 1, e^(±iθ)}, θ = "
        f"{table['true_rotation_deg']:.2f} deg (the true turn, from the model); the distance is "
        "the RMS gap of the best matching of the four eigenvalues to the ideal ones."
    )
    rows = [
        [
            f"`{row['method']}`",
            ", ".join(_complex(v) for v in row["eigenvalues"]),
            _number(row["deviation"]),
            f"{row['rotation_deg']:.2f}",
            f"{len(row['warnings'])}",
        ]
        for row in table["rows"]
    ]
    out += [""] + _table(
        ["estimator", "eigenvalues", "distance from ideal", "planned θ (deg)", "warnings"], rows
    )
    out += [
        "",
        "`linear` is the DLT of the paper's ref. [11], `reprojection` eq. 13, `full` eq. 17 and "
        "`bundle` the planner's default. With five gripper points the DLT maps the "
        "triangulated points exactly, so eq. 13 is already at its minimum there and "
        "`reprojection` returns the linear H. The paper's own numbers for Table I are not in "
        "the text this project has (the extraction lost the table's values); its claim is that "
        "the set from all three costs (eq. 17) is the closest to the expected form.",
    ]
    return out


def _table_ii(table: dict) -> list[str]:
    out = ["## Table II: synthesised against true intermediate views", ""]
    out.append(
        f"{table['task']}: the planned views k = 1..{table['views'] - 1} against the noise-free "
        "images at the true poses of the straight path (the knot LED on the segment, the turn "
        "uniform about one axis; joint angles by inverse kinematics of the model). Mean "
        "distance over the five points and both images, and that in % of the gripper's width "
        "in the image (the largest distance between two of its points)."
    )
    methods = table["methods"]
    header = ["view k", "gripper width (px)"]
    for method in methods:
        header += [f"`{method}` (px)", f"`{method}` (% width)"]
    first = next(iter(methods.values()))["per_view"]
    rows = []
    for i, row in enumerate(first):
        line = [str(row["view"]), f"{row['width_px']:.0f}"]
        for data in methods.values():
            view = data["per_view"][i]
            line += [f"{view['mean_px']:.2f}", f"{view['percent_of_width']:.1f}"]
        rows.append(line)
    out += [""] + _table(header, rows)
    out += [
        "",
        "The paper measured, on real images of an 80 px wide gripper, at most about 5 % of the "
        "width.",
    ]
    return out


def _monte_carlo(section: dict) -> list[str]:
    out = [f"## Monte Carlo: {section['tasks']} random tasks", ""]
    sizes = section["task_sizes"]
    out.append(
        "Random tasks like the paper's (`random-N`: both poses near the paper's, the gripper in "
        f"view along the straight path), the knot LED travelling {sizes['translation_mm'][0]:.0f}"
        f"-{sizes['translation_mm'][1]:.0f} mm and the gripper turning "
        f"{sizes['rotation_deg'][0]:.0f}-{sizes['rotation_deg'][1]:.0f} deg; each controller "
        "once per task, with the task's noise seed. The runs are in `monte-carlo/runs.jsonl`."
    )
    rows = []
    for tally in section["summary"]:
        name = tally["controller"]
        rows.append(
            [
                name,
                str(tally["runs"]),
                str(tally["converged_in_view"]),
                str(tally["fov_exit"]),
                str(tally["errors"]),
                str(tally["within_joint_error_target"]),
                _number(tally["final_joint_error_rad"]["median"]),
                _number(tally["max_path_deviation_mm"]["median"]),
                _number(tally["max_path_deviation_mm"]["p90"]),
                ", ".join(f"{k} {v}" for k, v in section["statuses"][name].items()),
            ]
        )
    out += [""] + _table(
        [
            "controller",
            "runs",
            "converged in view",
            "left the image",
            "errors",
            "within the joint target",
            "median joint error (rad)",
            "median knot-LED deviation (mm)",
            "p90 deviation (mm)",
            "statuses",
        ],  # fmt: skip
        rows,
    )
    for key, label in (("rotation", "gripper turn (deg)"), ("translation", "knot-LED travel (mm)")):
        out += ["", f"Converged in view, by {label}:", ""]
        rows = [
            [f"{b['low']:.0f}-{b['high']:.0f}", str(b["tasks"])]
            + [str(b["converged_in_view"][name]) for name in section["controllers"]]
            for b in section["bins"][key]
        ]
        out += _table([label, "tasks", *section["controllers"]], rows)
    out += [""] + [f"![{name}]({name})" for name in section["figures"]]
    return out


def render_markdown(report: dict) -> str:
    """The text of ``REPORT.md``."""
    out = [
        "# Park & Chung 2003, reproduced",
        "",
        f"Written by `{report['command']}` (drake_ibvs {report['versions']['drake_ibvs']}, "
        f"Drake {report['versions']['drake']}) in {report['wall_time_s']:.0f} s. Every number "
        "below is in `report.json`, from this run.",
        "",
    ]
    out += _cases(report)
    out += [""] + _table_i(report["table_i"])
    out += [""] + _table_ii(report["table_ii"])
    if report.get("monte_carlo") is not None:
        out += [""] + _monte_carlo(report["monte_carlo"])
    return "\n".join(out) + "\n"
