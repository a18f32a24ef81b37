"""Where the arm and the gripper hide their own LEDs from the cameras: a cheap screen for a
rendered occlusion scenario (benchmarks/README.md, "occlusion_search.py").

For each task (the paper cases and random-N) the scene is rendered by ``RenderEngineVtk`` with
the task's two cameras at the initial pose, the twelve exploration poses (each joint out by
+-``amplitude_rad``), ``--path-poses`` poses of the straight path (the knot LED on the segment,
the rotation on the geodesic, the joint vectors by IK from ``initial_q``: report.ground_truth) and
the goal; the LEDs are extracted as the diagram's rendered features are (each image alone).
An LED is *hidden* where its centre projects ``BORDER_PX`` inside the image but the
extractor does not see it (closer to the border a miss is *border*: the LED may be cut by
it). A candidate task sees every LED at the start, the exploration poses and the goal, and
has hidden LEDs (and none outside an image or at its border) along the path. The random
tasks rarely have every LED at both ends (LED 4 is often behind the gripper at one of them);
``--cross`` pairs the start of one task with the goal of another::

    python benchmarks/occlusion_search.py --tasks 40 --cross

Writes ``benchmarks/results/occlusion_search.json``: per task, the hidden LEDs at each pose.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "occlusion_search.json"
#: An LED centre this close to the border (px) may be cut by it: a miss there is "border",
#: not "hidden" (an LED, 9 mm in radius, is ~6 px in radius in these images).
BORDER_PX = 10.0


def renderer(scenario):
    """q -> ((4M,) rendered features, (2M,) seen, (2M,) centre inside the image, (2M,) centre
    ``BORDER_PX`` inside it)."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from drake_ibvs.station.arms import arm_named
    from drake_ibvs.station.cameras import rig_cameras
    from drake_ibvs.station.feature_source import add_feature_source
    from drake_ibvs.station.robot import add_robot, led_positions_from_q
    from drake_ibvs.vision.pinhole import CameraRig

    arm = arm_named(scenario.robot)
    cameras = rig_cameras(scenario.robot, scenario.cameras)
    rig = CameraRig(list(cameras))
    config = dataclasses.replace(scenario.features, source="rendered")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = add_robot(plant, arm)
    plant.Finalize()
    source, sensors = add_feature_source(
        builder, plant, scene_graph, robot, cameras, config, scenario.camera_period
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    def render(q: np.ndarray):
        plant.SetPositions(plant_context, robot.arm, np.asarray(q, float))
        images = [s.color_image_output_port().Eval(s.GetMyContextFromRoot(context)).data
                  for s in sensors]  # fmt: skip
        found, seen = source.extract(*images)
        uv, _ = rig.project(led_positions_from_q(q, arm))
        inside = rig.in_image(uv, 0.0).reshape(-1)
        clear = rig.in_image(uv, BORDER_PX).reshape(-1)
        return found, seen.astype(bool), inside, clear

    return render


def _names(mask: np.ndarray) -> list[str]:
    """Names of the points of a (2M,) mask ("left led3")."""
    m = len(mask) // 2
    return [f"{('left', 'right')[i // m]} led{i % m}" for i in np.flatnonzero(mask)]


def judge(seen: np.ndarray, inside: np.ndarray, clear: np.ndarray) -> dict:
    """The LEDs not seen at one pose: hidden (centre well inside), at the border, outside."""
    return {
        "hidden": _names(clear & ~seen),
        "border": _names(inside & ~clear & ~seen),
        "outside": int((~inside).sum()),
    }


def _clean_pose(pose: dict) -> bool:
    return not (pose["hidden"] or pose["border"] or pose["outside"])


def load_pair(name: str):
    """The task ``name``, or for ``A/B`` the initial pose of task A and the goal of task B."""
    from drake_ibvs.diagram.tasks import load_task

    if "/" not in name:
        return load_task(name)
    first, second = (load_task(part) for part in name.split("/"))
    return first.replace(name=name, description=name, goal_q=list(second.goal_q))


def screen(name: str, path_poses: int, render) -> dict:
    from drake_ibvs.report.ground_truth import path_joint_angles
    from drake_ibvs.station.arms import arm_named

    task = load_pair(name)
    arm = arm_named(task.robot)
    q0, q1 = np.asarray(task.initial_q, float), np.asarray(task.goal_q, float)
    amplitude = task.exploration.amplitude_rad
    fractions = np.linspace(0.0, 1.0, path_poses)
    path = path_joint_angles(arm, q0, q1, path_poses - 1, task.planner.knot_index)
    row: dict = {"task": name, "description": task.description}
    for label, q in [("initial", q0), ("goal", q1)] + [
        (f"exploration q{j + 1} {'+-'[k]}", q0 + sign * amplitude * np.eye(6)[j])
        for j in range(6)
        for k, sign in enumerate((1.0, -1.0))
    ]:
        row.setdefault("ends_and_exploration", {})[label] = judge(*render(q)[1:])
    row["path"] = []
    for f, q in zip(fractions, path, strict=True):
        row["path"].append({"fraction": float(f), **judge(*render(q)[1:])})
    clean_ends = all(_clean_pose(v) for v in row["ends_and_exploration"].values())
    row["clean_ends"] = clean_ends
    row["hidden_on_path"] = sum(bool(p["hidden"]) for p in row["path"])
    row["outside_on_path"] = sum(bool(p["outside"] or p["border"]) for p in row["path"])
    row["candidate"] = bool(clean_ends and row["hidden_on_path"] and not row["outside_on_path"])
    return row


def _clean(row: dict, start: bool) -> bool:
    """Whether every LED is seen at the start and the exploration poses (or at the goal)."""
    poses = row["ends_and_exploration"]
    chosen = [k for k in poses if (k != "goal") == start]
    return all(_clean_pose(poses[k]) for k in chosen)


def _print(row: dict) -> None:
    marks = [f"{p['fraction']:.2f}: {' '.join(p['hidden'])}" for p in row["path"] if p["hidden"]]
    print(f"{row['task']}: clean ends {row['clean_ends']}; {'; '.join(marks)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=40, help="random tasks 0..N-1 (40)")
    parser.add_argument("--first", type=int, default=0, help="first random task (0)")
    parser.add_argument(
        "--pairs", nargs="+", default=[], help="also tasks A/B: initial pose of A, goal of B"
    )
    parser.add_argument(
        "--cross",
        action="store_true",
        help="then also every pair A/B of a task A whose start and exploration poses see every "
        "LED and a task B whose goal does",
    )
    parser.add_argument("--no-random", action="store_true", help="only the paper cases, pairs")
    parser.add_argument("--path-poses", type=int, default=21)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    randoms = [] if args.no_random else range(args.first, args.first + args.tasks)
    names = ["paper-case1", "paper-case2", *(f"random-{i}" for i in randoms), *args.pairs]
    wall = time.perf_counter()
    render = renderer(load_pair(names[0]))  # every PUMA task has the paper's cameras
    rows = []
    for name in names:
        row = screen(name, args.path_poses, render)
        rows.append(row)
        _print(row)
    if args.cross:
        starts = [r["task"] for r in rows if "/" not in r["task"] and _clean(r, start=True)]
        goals = [r["task"] for r in rows if "/" not in r["task"] and _clean(r, start=False)]
        pairs = [f"{a}/{b}" for a in starts for b in goals if a != b]
        names += pairs
        for name in pairs:
            row = screen(name, args.path_poses, render)
            rows.append(row)
            _print(row)
    result = {
        "config": {"tasks": names, "path_poses": args.path_poses},
        "wall_time_s": time.perf_counter() - wall,
        "candidates": [row["task"] for row in rows if row["candidate"]],
        "tasks": rows,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["candidates"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
