"""The kinematic facts of the UR5e task (``drake_ibvs.station.ur5e``, scenario ``ur5e-case1``).

Numpy only (the UR5e's standard-DH model, the gripper's LED layout and pinhole cameras), no
Drake loop:

* the task's size: how far the knot LED (LED 0) moves and how far the gripper turns;
* the straight screw path between the two tool poses (the path the planner synthesises): pose
  k of n turns by k theta / n about the axis through the knot LED while the knot LED moves on
  the segment; the joint vectors along it by Newton's method from ``initial_q``; the smallest
  image margin of any LED in either camera, the smallest manipulability sqrt(det(J J^T)) of
  the flange's geometric Jacobian, and the smallest |sin q3| (elbow stretched at 0) and
  |sin q5| (wrist singular at 0) along it; the margins at the exploration poses (each joint
  out by +-0.1 rad from ``initial_q``);
* plain IBVS with the exact stereo image Jacobian (by central differences of the same
  model at the current q): q_{k+1} = q_k - lambda dt J^+ (s - s*), lambda = 3.75 1/s,
  dt = 0.1 s, with the features of the current q (``delay 0``, the classic law) and with
  those of the previous camera period (``delay 1``, as the sampled loop of the Drake diagram
  sees them); the first time an LED leaves an image, and the smallest margin;
* the smallest distance between two LED centres in either image along the path and at the
  exploration poses (an LED sphere is ~5 px in radius: centres closer than ~11 px hide part
  of one LED behind the other and pull its rendered centroid off), and the LED image radius;
* the lowest elbow, wrist or flange frame above the floor, along the path and at the
  exploration poses;
* with ``--render``: the arm and the gripper rendered by ``RenderEngineVtk`` with the two
  cameras at eleven poses of the straight path (the initial pose, every tenth of the path,
  the goal) and at the twelve exploration poses, the LEDs extracted as the diagram's
  rendered features are, and compared with their projections (which LEDs are found, how far
  each centroid is from the projected centre);
* with ``--random-tasks N``: which LEDs are found, rendered so, at the start and the goal of
  the UR5e random tasks 0 .. N-1.

``--scenario NAME|FILE`` measures the poses and cameras of another scenario instead (a
candidate task or rig, e.g. from ``ur5e_rig_search.py``). Writes
``benchmarks/results/ur5e_task.json``::

    python benchmarks/ur5e_task.py --render --random-tasks 20
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from drake_ibvs.station.arms import UR5E
from drake_ibvs.station.cameras import DEFAULT_RIGS
from drake_ibvs.station.robot import (
    KNOT_LED,
    LED_POSITIONS_GRIPPER,
    LED_RADIUS,
    led_positions_at_poses,
    led_positions_from_q,
    straight_path_poses,
)
from drake_ibvs.station.ur5e import UR5E_GOAL_Q, UR5E_INITIAL_Q, UR5E_JOINT_LIMITS
from drake_ibvs.vision.pinhole import CameraRig, PinholeCamera

UR5E_CAMERAS = DEFAULT_RIGS["ur5e"]
DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "ur5e_task.json"
GAIN = 3.75
PERIOD = 0.1
EXPLORATION_RAD = 0.1


def rig(configs=UR5E_CAMERAS) -> CameraRig:
    """The true stereo rig of the camera configurations (``PinholeCameraConfig``)."""
    return CameraRig(
        [
            PinholeCamera.from_pose(c.width, c.height, c.focal_length_px, c.xyz, c.rpy)
            for c in configs
        ]
    )


def margin_px(cameras: CameraRig, points_W: np.ndarray) -> float:
    """Smallest distance (px) of any point (..., 3) from any image border; < 0 = outside."""
    uv, depth = cameras.project(np.asarray(points_W).reshape(-1, 3))
    if np.any(depth <= 0):
        return -np.inf
    size = np.array([[c.width, c.height] for c in cameras.cameras], float)[:, None, :]
    return float(np.min(np.minimum(uv + 0.5, size - 0.5 - uv)))


def min_separation_px(cameras: CameraRig, leds_W: np.ndarray) -> float:
    """Smallest distance (px) between two LED centres in one image, over poses (..., M, 3)."""
    leds_W = np.asarray(leds_W).reshape(-1, len(LED_POSITIONS_GRIPPER), 3)
    uv = np.array([cameras.project(leds)[0] for leds in leds_W])  # (K, N, M, 2)
    distance = np.linalg.norm(uv[..., :, None, :] - uv[..., None, :, :], axis=-1)
    upper = np.triu_indices(leds_W.shape[1], 1)
    return float(distance[..., upper[0], upper[1]].min())


def led_radius_px(cameras: CameraRig, leds_W: np.ndarray) -> tuple[float, float]:
    """Smallest and largest image radius (px) of an LED sphere over poses (..., M, 3)."""
    _, depth = cameras.project(np.asarray(leds_W).reshape(-1, 3))
    focal = np.array([c.fx for c in cameras.cameras])[:, None]
    radius = focal * LED_RADIUS / depth
    return float(radius.min()), float(radius.max())


def lowest_joint_height_m(qs: np.ndarray) -> float:
    """Lowest height above the floor (m) of the DH frame origins 2-6 (elbow to flange)."""
    return float(min(UR5E.forward_kinematics(q, n)[2, 3] for q in qs for n in range(2, 7)))


def exploration_poses(q0: np.ndarray) -> list[np.ndarray]:
    """The twelve exploration poses: each joint out by +-0.1 rad from q0."""
    return [q0 + sign * EXPLORATION_RAD * e for e in np.eye(6) for sign in (1, -1)]


def features(cameras: CameraRig, q: np.ndarray) -> np.ndarray:
    """(4M,) stacked pixels of the LEDs at q."""
    uv, _ = cameras.project(led_positions_from_q(q, UR5E))
    return uv.ravel()


def image_jacobian(cameras: CameraRig, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(4M, 6) d features / d q by central differences."""
    steps = h * np.eye(6)
    return np.column_stack(
        [(features(cameras, q + dq) - features(cameras, q - dq)) / (2 * h) for dq in steps]
    )


def _pose_error(T: np.ndarray, T_goal: np.ndarray) -> np.ndarray:
    """(6,) translation and rotation vector (world axes) from T to T_goal."""
    rotation = Rotation.from_matrix(T_goal[:3, :3] @ T[:3, :3].T).as_rotvec()
    return np.concatenate([T_goal[:3, 3] - T[:3, 3], rotation])


def geometric_jacobian(q: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """(6, 6) flange velocity (linear; angular, world axes) per joint rate."""
    T = UR5E.forward_kinematics(q)
    return np.column_stack(
        [_pose_error(T, UR5E.forward_kinematics(q + h * e)) / h for e in np.eye(6)]
    )


def inverse_kinematics(T_goal: np.ndarray, q_start: np.ndarray) -> np.ndarray:
    """Joint vector reaching the flange pose T_goal, by Newton's method from q_start."""
    q = np.array(q_start, dtype=float)
    for _ in range(50):
        error = _pose_error(UR5E.forward_kinematics(q), T_goal)
        if np.linalg.norm(error) < 1e-13:
            return q
        q = q + np.linalg.solve(geometric_jacobian(q), error)
    raise RuntimeError(f"inverse kinematics did not converge (error {np.linalg.norm(error)})")


def screw_path(q0: np.ndarray, q1: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n + 1, 4, 4) flange poses and (n + 1, 6) joint vectors along the straight path."""
    poses = straight_path_poses(UR5E, q0, q1, np.arange(n + 1) / n, KNOT_LED)
    qs = [np.asarray(q0, float)]
    for T in poses[1:]:
        qs.append(inverse_kinematics(T, qs[-1]))
    return poses, np.array(qs)


def plain_ibvs(cameras: CameraRig, q0, q_goal, delay: int, duration: float) -> dict:
    """Plain IBVS, exact J at the current q; features ``delay`` periods old."""
    s_goal = features(cameras, q_goal)
    q = np.asarray(q0, float)
    history = [features(cameras, q)] * (delay + 1)
    exit_time, smallest = None, np.inf
    steps = int(round(duration / PERIOD))
    for k in range(steps + 1):
        m = margin_px(cameras, led_positions_from_q(q, UR5E))
        smallest = min(smallest, m)
        if m < 0 and exit_time is None:
            exit_time = round(k * PERIOD, 10)
        if k == steps or not np.isfinite(m):
            break
        history.append(features(cameras, q))
        s = history[-1 - delay]
        q = q - GAIN * PERIOD * np.linalg.pinv(image_jacobian(cameras, q)) @ (s - s_goal)
    final = float(np.sqrt(np.mean((features(cameras, q) - s_goal) ** 2)))
    return {
        "delay_periods": delay,
        "exit_time_s": exit_time,
        "min_margin_px": smallest,
        "final_rms_error_px": final,
    }


def measure(
    configs=UR5E_CAMERAS,
    q0: np.ndarray = UR5E_INITIAL_Q,
    q1: np.ndarray = UR5E_GOAL_Q,
    path_steps: int = 60,
    duration: float = 10.0,
) -> dict:
    """The task's kinematic facts (module docstring) with these cameras and poses."""
    cameras = rig(configs)
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    T0, T1 = UR5E.forward_kinematics(q0), UR5E.forward_kinematics(q1)
    leds0, leds1 = led_positions_from_q(q0, UR5E), led_positions_from_q(q1, UR5E)
    poses, qs = screw_path(q0, q1, path_steps)
    path_leds = led_positions_at_poses(poses)
    exploration = np.array([led_positions_from_q(q, UR5E) for q in exploration_poses(q0)])
    manipulability = [
        np.sqrt(abs(np.linalg.det(geometric_jacobian(q) @ geometric_jacobian(q).T))) for q in qs
    ]
    lower, upper = UR5E_JOINT_LIMITS.T
    return {
        "initial_q": q0.tolist(),
        "goal_q": q1.tolist(),
        "knot_translation_mm": 1e3 * float(np.linalg.norm(leds1[KNOT_LED] - leds0[KNOT_LED])),
        "flange_translation_mm": 1e3 * float(np.linalg.norm(T1[:3, 3] - T0[:3, 3])),
        "rotation_deg": float(
            np.degrees(Rotation.from_matrix(T1[:3, :3] @ T0[:3, :3].T).magnitude())
        ),
        "margin_px": {
            "initial": margin_px(cameras, leds0),
            "goal": margin_px(cameras, leds1),
            "straight_path": margin_px(cameras, path_leds),
            "exploration": margin_px(cameras, exploration),
        },
        "min_led_separation_px": {
            "straight_path": min_separation_px(cameras, path_leds),
            "exploration": min_separation_px(cameras, exploration),
        },
        "led_radius_px": {
            "straight_path": led_radius_px(cameras, path_leds),
            "exploration": led_radius_px(cameras, exploration),
        },
        "path_steps": path_steps,
        "path_ik_matches_goal_rad": float(np.abs(qs[-1] - q1).max()),
        "path_min_manipulability": float(min(manipulability)),
        "path_manipulability_at_ends": [float(manipulability[0]), float(manipulability[-1])],
        "path_min_abs_sin_q3": float(np.abs(np.sin(qs[:, 2])).min()),
        "path_min_abs_sin_q5": float(np.abs(np.sin(qs[:, 4])).min()),
        "path_min_distance_to_limits_rad": float(np.min(np.minimum(qs - lower, upper - qs))),
        "lowest_joint_height_m": {
            "straight_path": lowest_joint_height_m(qs),
            "exploration": lowest_joint_height_m(np.array(exploration_poses(q0))),
        },
        "plain_ibvs": [plain_ibvs(cameras, q0, q1, delay, duration) for delay in (0, 1)],
        "gain_per_s": GAIN,
        "period_s": PERIOD,
    }


def renderer(configs=UR5E_CAMERAS):
    """A function q -> ((4M,) extracted features, (2M,) bool seen) of the scene rendered by
    ``RenderEngineVtk`` (arm, gripper, work cell) with these cameras, the LEDs extracted as
    the diagram's rendered features are (each image judged alone)."""
    from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from drake_ibvs.station.robot import LED_COLORS, add_robot
    from drake_ibvs.systems.stereo_feature_extractor import (
        StereoFeatureExtractor,
        make_rgbd_sensor,
    )

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = add_robot(plant, UR5E, add_workcell=True)
    plant.Finalize()
    scene_graph.AddRenderer("renderer", MakeRenderEngineVtk(RenderEngineVtkParams()))
    sensors = [
        builder.AddSystem(make_rgbd_sensor(cam, scene_graph.world_frame_id(), "renderer"))
        for cam in rig(configs).cameras
    ]
    for sensor in sensors:
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    extractor = StereoFeatureExtractor(LED_COLORS, PERIOD)

    def render(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        plant.SetPositions(plant_context, robot.arm, np.asarray(q, float))
        images = [
            s.color_image_output_port().Eval(s.GetMyContextFromRoot(context)).data for s in sensors
        ]
        found, seen = extractor.extract(*images)
        return found, seen.astype(bool)

    return render


def render_check(
    configs=UR5E_CAMERAS,
    q0: np.ndarray = UR5E_INITIAL_Q,
    q1: np.ndarray = UR5E_GOAL_Q,
    path_poses: int = 11,
    path_steps: int = 60,
) -> list[dict]:
    """Rendered LEDs vs their projections along the path and at the exploration poses."""
    cameras = rig(configs)
    render = renderer(configs)
    _, qs = screw_path(q0, q1, path_steps)
    fractions = np.linspace(0.0, 1.0, path_poses)
    poses = [(f"path {f:.2f}", qs[int(round(f * path_steps))]) for f in fractions]
    poses += [
        (f"exploration q{i // 2 + 1} {'+-'[i % 2]}0.1", q)
        for i, q in enumerate(exploration_poses(q0))
    ]
    rows = []
    for pose, q in poses:
        found, seen = render(q)
        error = np.linalg.norm((found - features(cameras, q)).reshape(-1, 2), axis=1)  # (2M,)
        rows.append(
            {
                "pose": pose,
                "leds_found": int(seen.sum()),
                "leds_missing": _missing(seen),
                "max_centroid_error_px": float(error[seen].max()) if seen.any() else None,
            }
        )
    return rows


def _missing(seen: np.ndarray) -> list[str]:
    m = len(seen) // 2
    return [f"{('left', 'right')[i // m]} led{i % m}" for i in np.flatnonzero(~seen)]


def random_tasks_check(count: int) -> dict:
    """The rendered LEDs at the start and the goal of the UR5e random tasks 0 .. count - 1
    (``drake-ibvs simulate random-N --robot ur5e``, drawn around ``ur5e-case1``)."""
    from drake_ibvs.diagram.tasks import load_task

    render = renderer(DEFAULT_RIGS["ur5e"])
    rows = []
    for n in range(count):
        task = load_task(f"random-{n}", robot="ur5e")
        seen = [render(q)[1] for q in (task.initial_q, task.goal_q)]
        rows.append(
            {
                "task": task.name,
                "description": task.description,
                "leds_missing_initial": _missing(seen[0]),
                "leds_missing_goal": _missing(seen[1]),
            }
        )
    whole = [not (row["leds_missing_initial"] or row["leds_missing_goal"]) for row in rows]
    return {"tasks": rows, "tasks_with_every_led_at_both_ends": int(sum(whole))}


def rendered_summary(rows: list[dict]) -> dict:
    """Per pose set (straight path, exploration): poses with all ten LEDs, largest error."""
    summary = {}
    for key, prefix in (("straight_path", "path"), ("exploration", "exploration")):
        chosen = [row for row in rows if row["pose"].startswith(prefix)]
        errors = [row["max_centroid_error_px"] for row in chosen if row["leds_found"]]
        summary[key] = {
            "poses": len(chosen),
            "poses_with_every_led_found": sum(row["leds_found"] == 10 for row in chosen),
            "max_centroid_error_px": max(errors) if errors else None,
        }
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--output",
        type=Path,
        help=f"JSON path (default: {DEFAULT_OUTPUT.name}, with --scenario ur5e_task_STEM.json)",
    )
    parser.add_argument(
        "--render",
        action="store_true",
        help="also render the LEDs along the path and at the exploration poses (RenderEngineVtk)",
    )
    parser.add_argument(
        "--random-tasks",
        type=int,
        default=0,
        metavar="N",
        help="also render the start and the goal of the UR5e random tasks 0 .. N-1",
    )
    parser.add_argument(
        "--scenario",
        help="take the poses and cameras of this scenario (built-in name or YAML path) instead "
        "of the station's UR5e task and rig, to judge a candidate",
    )
    args = parser.parse_args()
    configs, q0, q1 = UR5E_CAMERAS, UR5E_INITIAL_Q, UR5E_GOAL_Q
    if args.scenario is not None:
        from drake_ibvs.diagram.scenario import load_scenario

        scenario = load_scenario(args.scenario)
        configs = DEFAULT_RIGS["ur5e"] if scenario.cameras is None else scenario.cameras
        q0, q1 = np.asarray(scenario.initial_q), np.asarray(scenario.goal_q)
    result = measure(configs, q0, q1)
    result["cameras"] = [c.as_dict() for c in configs]
    if args.render:
        rows = render_check(configs, q0, q1)
        result["rendered"] = rows
        result["rendered_summary"] = rendered_summary(rows)
    if args.random_tasks:
        result["random_tasks_rendered"] = random_tasks_check(args.random_tasks)
    print(json.dumps(result, indent=1))
    output = args.output
    if output is None and args.scenario is not None:
        output = DEFAULT_OUTPUT.with_name(f"ur5e_task_{Path(args.scenario).stem}.json")
    output = output or DEFAULT_OUTPUT
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
