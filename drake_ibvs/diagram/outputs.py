"""What a run writes to its output folder: summary.json, details.json (with the scenario),
the image-plane and error plots and the Meshcat replay."""

from __future__ import annotations

import json
from pathlib import Path

from pydrake.geometry import Meshcat

from drake_ibvs.analysis import metrics, plots
from drake_ibvs.diagram.builder import DiagramHandles
from drake_ibvs.diagram.scenario import dump_scenario
from drake_ibvs.station.robot import LED_COLORS

__all__ = ["write_outputs"]


def write_outputs(output: Path, summary, handles: DiagramHandles, meshcat: Meshcat | None) -> None:
    """summary.json, details.json (with the scenario), the plots and the Meshcat replay."""
    output.mkdir(parents=True, exist_ok=True)
    (output / "summary.json").write_text(summary.to_json() + "\n")
    details = dict(summary.details, scenario_yaml=dump_scenario(handles.scenario))
    (output / "details.json").write_text(json.dumps(details, indent=2) + "\n")
    logs = summary.logs
    assert logs is not None
    m = handles.num_points
    executed = metrics.split_stereo(logs.features)
    goal = metrics.split_stereo(logs.goal_features)
    planned = None if logs.planned_path is None else metrics.split_stereo(logs.planned_path)
    label = (
        f"{handles.scenario.name}: {handles.scenario.planner.reference}, "
        f"{handles.scenario.jacobian} J"
    )
    for c, cam in enumerate(handles.cameras):
        name = ("left", "right")[c]
        plots.plot_image_tracks(
            output / f"image_tracks_{name}.png",
            executed[:, c],
            goal[c],
            cam.width,
            cam.height,
            planned=None if planned is None else planned[:, c],
            colors=LED_COLORS[:m],
            title=f"{label} — {name} camera",
        )
    plots.plot_image_error(
        output / "image_error.png",
        logs.times,
        metrics.image_error_rms(logs.features, logs.goal_features),
        tolerance_px=handles.scenario.simulation.convergence_tolerance_px,
        servo_start_s=logs.servo_start,
        title=label,
    )
    plots.plot_joint_errors(
        output / "joint_errors.png", logs.times, logs.q, handles.goal_q, title=label
    )
    if meshcat is not None:
        (output / "replay.html").write_text(meshcat.StaticHtml())
