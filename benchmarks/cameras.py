"""Where to put the two fixed cameras: the measurements behind models/README.md ("Cameras").

Usage::

    python benchmarks/cameras.py                 # default rig + search + direct-IBVS study
    python benchmarks/cameras.py --skip-render   # no VTK visibility check (geometry only)
    python benchmarks/cameras.py --output /tmp/cameras.json

Everything here is ground truth (the true model and cameras), for choosing the simulated rig;
nothing of it reaches the planner, the estimator or the controller.

(a) The default rig (``station.cameras.DEFAULT_RIGS``): border margins of the LED centres at the
    initial and goal poses of both cases, along the ideal planned path (docs/design.md §2: the knot
    LED on the straight line, rotation about it) and at the exploration's "out" poses
    (initial q + 0.1 rad on one joint); LED image radius and smallest LED-to-LED distance; the
    smallest singular value of the stereo image Jacobian (4M x 6, px/rad) at the goals and the
    per-joint noise floor it implies, 1.76 px * sqrt(g / (2 - g)) * max_j sqrt((J^T J)^-1)_jj
    (the steady-state standard deviation of q of the sampled loop q+ = q - g J^+ (s - s*) with
    g = gain * period and U[-3, 3] px + rounding noise, 1.76 px RMS per coordinate).
(b) A search over convergent rigs (both cameras aimed at one fixation point, the baseline
    horizontal and perpendicular to the viewing direction): azimuth and elevation of the
    viewing direction, distance and baseline; for each rig the focal length is the largest
    that keeps ``--key-margin`` px at the initial / goal poses and ``--path-margin`` px along
    the planned paths and the exploration, and the fixation point is moved until the points'
    bounding box is centred. In order of the noise floor, rigs are rendered (RenderEngineVtk)
    at the initial and both goal poses and at joint-space midpoints: a rig is "visible" when
    every LED's blob centroid is within 2 px of its projected centre in both images (until
    ``--visible-wanted`` visible rigs are found).
(c) Plain IBVS (the "direct" baseline) with the exact Jacobian, on a kinematic model of the
    loop (the controller's law, gain 2 1/s and PUMA-like joint-velocity limits, one period of
    feature delay, no noise): how far its features go beyond the bounding box (per camera, per
    image axis) of the start image, the goal image and the ideal planned path, and their
    smallest distance
    from an image border (negative: a field-of-view exit). A positive excess larger than the
    margin is needed for a field-of-view exit that the planned run would not also have.
    Measured for every rig of the search with J at the current q (``--jacobian true``) and J
    at the goal held constant (``true-desired``), and on the default rig for variants of the
    law.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from drake_ibvs.control.ibvs_law import PUMA560_MAX_JOINT_VELOCITY, ibvs_joint_velocity  # noqa: E402
from drake_ibvs.station.arms import PUMA560  # noqa: E402
from drake_ibvs.station.cameras import DEFAULT_RIGS  # noqa: E402
from drake_ibvs.station.robot import LED_RADIUS, led_positions_from_q  # noqa: E402

DEFAULT_CAMERAS = DEFAULT_RIGS["puma560"]
from drake_ibvs.diagram.scenario import load_scenario  # noqa: E402
from drake_ibvs.vision.pinhole import PinholeCamera  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "cameras.json"
NOISE_RMS_PX = 1.76  # U[-3, 3] plus rounding, per coordinate
SIZE = 300


def _scenario_poses():
    c1, c2 = load_scenario("paper-case1"), load_scenario("paper-case2")
    q0 = np.asarray(c1.initial_q, float)
    return c1, q0, np.asarray(c1.goal_q, float), np.asarray(c2.goal_q, float)


CASE1, Q0, QG1, QG2 = _scenario_poses()
#: The law of the rig study: gain 2 1/s with the PUMA-like joint-velocity limits, the
#: scenarios' servo when the rig was chosen. With the scenarios' servo now (3.75 1/s, no limits)
#: plain IBVS leaves the image on the default rig (the variant below).
GAIN = 2.0
GAIN_PERIOD = GAIN * CASE1.camera_period
LIMITS = np.asarray(PUMA560_MAX_JOINT_VELOCITY, float)


def planned_path(qa: np.ndarray, qb: np.ndarray, samples: int = 21, knot: int = 0) -> np.ndarray:
    """(samples, M, 3) LED positions along the ideal plan (docs/design.md §2)."""
    Ta, Tb = PUMA560.forward_kinematics(qa), PUMA560.forward_kinematics(qb)
    Pa, Pb = led_positions_from_q(qa), led_positions_from_q(qb)
    rotvec = Rotation.from_matrix(Tb[:3, :3] @ Ta[:3, :3].T).as_rotvec()
    G0, Gn = Pa[knot], Pb[knot]
    return np.array(
        [
            (Pa - G0) @ Rotation.from_rotvec(f * rotvec).as_matrix().T + G0 + f * (Gn - G0)
            for f in np.linspace(0.0, 1.0, samples)
        ]
    )


KEY = {"initial": led_positions_from_q(Q0), "goal1": led_positions_from_q(QG1),
       "goal2": led_positions_from_q(QG2)}  # fmt: skip
PATHS = np.concatenate([planned_path(Q0, QG1), planned_path(Q0, QG2)])
EXPLORATION = np.array(
    [led_positions_from_q(Q0 + CASE1.exploration.amplitude_rad * np.eye(6)[i]) for i in range(6)]
)


def features(cams, q) -> np.ndarray:
    p = led_positions_from_q(q)
    return np.concatenate([c.project(p)[0].ravel() for c in cams])


def jacobian(cams, q, eps: float = 1e-6) -> np.ndarray:
    """(4M, 6) stereo image Jacobian by forward differences of the DH model (px/rad)."""
    s0 = features(cams, q)
    return np.column_stack([(features(cams, q + eps * e) - s0) / eps for e in np.eye(6)])


def noise_floor(cams, q) -> float:
    """Largest per-joint steady-state standard deviation of q (rad), module docstring."""
    J = jacobian(cams, q)
    covariance = np.linalg.inv(J.T @ J)
    factor = np.sqrt(GAIN_PERIOD / (2.0 - GAIN_PERIOD))
    return float(NOISE_RMS_PX * factor * np.sqrt(np.diag(covariance)).max())


def margin(cams, points) -> float:
    """Smallest distance (px) of the points' projections from an image border."""
    out = np.inf
    for c in cams:
        uv, depth = c.project(np.reshape(points, (-1, 3)))
        if np.any(depth <= 0.05):
            return -np.inf
        out = min(out, uv.min() + 0.5, SIZE - 0.5 - uv.max())
    return float(out)


def rig_metrics(cams) -> dict:
    out = {
        "focal_length_px": float(cams[0].fx),
        "baseline_m": float(np.linalg.norm(cams[0].X_WC[:3, 3] - cams[1].X_WC[:3, 3])),
        "margin_key_px": min(margin(cams, p) for p in KEY.values()),
        "margin_path_px": margin(cams, PATHS),
        "margin_exploration_px": margin(cams, EXPLORATION),
    }
    depth = min(float(c.project(PATHS.reshape(-1, 3))[1].min()) for c in cams)
    out["led_radius_px_max"] = float(cams[0].fx * LED_RADIUS / depth)
    spacing = []
    for points in KEY.values():
        for c in cams:
            uv = c.project(points)[0]
            spacing.append(min(np.linalg.norm(a - b) for a, b in itertools.combinations(uv, 2)))
    out["min_led_spacing_px"] = float(min(spacing))
    for name, q in (("goal1", QG1), ("goal2", QG2)):
        J = jacobian(cams, q)
        out[f"sigma_min_{name}_px_per_rad"] = float(np.linalg.svd(J, compute_uv=False)[-1])
        out[f"noise_floor_{name}_rad"] = noise_floor(cams, q)
    return out


def look_at(eye, target, f: float) -> PinholeCamera:
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    X[:3, 3] = eye
    return PinholeCamera(SIZE, SIZE, f, f, (SIZE - 1) / 2, (SIZE - 1) / 2, X)


def convergent_rig(azimuth, elevation, distance, baseline, key_margin, path_margin):
    """The rig of the module docstring (b), or None if some point is behind a camera."""
    everything = np.concatenate([np.concatenate(list(KEY.values())), PATHS.reshape(-1, 3),
                                 EXPLORATION.reshape(-1, 3)])  # fmt: skip
    a, e = np.radians(azimuth), np.radians(elevation)
    d = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])  # target -> rig
    side = np.cross([0.0, 0.0, 1.0], d)
    side /= np.linalg.norm(side)
    target = everything.mean(axis=0)

    def cameras(f):
        centre = target + distance * d
        return [look_at(centre - side * baseline / 2, target, f),
                look_at(centre + side * baseline / 2, target, f)]  # fmt: skip

    for _ in range(4):  # centre the bounding box
        shift = np.zeros(3)
        for c in cameras(1.0):
            uv, depth = c.project(everything)
            if np.any(depth <= 0.2):
                return None
            offset = (uv.min(axis=0) + uv.max(axis=0)) / 2 - (SIZE - 1) / 2
            shift += c.X_WC[:3, :3] @ np.array([offset[0], offset[1], 0.0]) * distance / 2
        target = target + shift
    unit = cameras(1.0)

    def f_max(points, m):
        extent = max(np.abs(c.project(points)[0] - (SIZE - 1) / 2).max() for c in unit)
        return ((SIZE - 1) / 2 - m) / extent

    f = min(f_max(np.concatenate(list(KEY.values())), key_margin),
            f_max(np.concatenate([PATHS.reshape(-1, 3), EXPLORATION.reshape(-1, 3)]),
                  path_margin))  # fmt: skip
    return cameras(f), target


def direct_run(cams, q_goal, law=None, duration: float = 6.0) -> dict[str, float]:
    """Plain IBVS with the exact J on the kinematic loop (docstring (c)).

    ``law`` may set ``gain``, ``limits``, ``rows`` (the feature rows servoed on) and
    ``jacobian_at`` ("current": J(q) every period, "desired": J(q_goal) held constant, "mean":
    their mean; ``TrueImageJacobian``'s policies).

    Returns:
        ``excess_px`` beyond the box of the start image, goal image and ideal planned path;
        ``border_margin_px``, the smallest distance of the run's features from an image
        border (negative: a field-of-view exit); ``final_joint_error_rad``, max |q - q_goal|.
    """
    law = law or {}
    gain = law.get("gain", GAIN)
    limits = law.get("limits", LIMITS)
    rows = law.get("rows")
    at = law.get("jacobian_at", "current")
    dt = CASE1.camera_period
    goal = features(cams, q_goal)
    J_goal = jacobian(cams, q_goal)
    q = Q0.copy()
    delayed = features(cams, q)
    visited = [q.copy()]
    for _ in range(int(round(duration / dt))):
        s = features(cams, q)
        if at == "desired":
            J = J_goal
        else:
            J = jacobian(cams, q)
            if at == "mean":
                J = 0.5 * (J + J_goal)
        sel = slice(None) if rows is None else rows
        q_dot = ibvs_joint_velocity(
            J[sel], delayed[sel], goal[sel], gain, max_joint_velocity=limits, damping=1.0
        )
        delayed = s
        q = q + dt * q_dot
        visited.append(q.copy())
        if not np.all(np.isfinite(q)) or np.abs(q).max() > 50:
            break
    path = planned_path(Q0, q_goal).reshape(-1, 3)
    reference = np.concatenate([path, KEY["initial"], led_positions_from_q(q_goal)])
    excess = -np.inf
    for c in cams:
        box = c.project(reference)[0]
        lo, hi = box.min(axis=0), box.max(axis=0)
        seen = np.concatenate([c.project(led_positions_from_q(v))[0] for v in visited])
        seen = seen[np.all(np.isfinite(seen), axis=1)]
        excess = max(excess, float(np.max(lo - seen)), float(np.max(seen - hi)))
    run_points = np.concatenate([led_positions_from_q(v) for v in visited])
    return {
        "excess_px": excess,
        "border_margin_px": margin(cams, run_points),
        "final_joint_error_rad": float(np.max(np.abs(q - q_goal))),
    }


class _Renderer:
    """Both cameras of a rig rendered with RenderEngineVtk, LEDs extracted as in the loop."""

    def __init__(self, cams) -> None:
        from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        from drake_ibvs.station.robot import LED_COLORS, add_robot
        from drake_ibvs.systems.stereo_feature_extractor import (
            StereoFeatureExtractor,
            make_rgbd_sensor,
        )

        builder = DiagramBuilder()
        self.plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self.robot = add_robot(self.plant)
        self.plant.Finalize()
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        self.sensors = [
            builder.AddSystem(make_rgbd_sensor(c, scene_graph.world_frame_id(), "vtk"))
            for c in cams
        ]
        for s in self.sensors:
            builder.Connect(scene_graph.get_query_output_port(), s.query_object_input_port())
        self.context = builder.Build().CreateDefaultContext()
        self.cams = cams
        self.extractor = StereoFeatureExtractor(LED_COLORS, 0.1)

    def worst_centroid_error(self, q) -> float:
        ctx = self.plant.GetMyMutableContextFromRoot(self.context)
        self.plant.SetPositions(ctx, self.robot.arm, q)
        images = [
            s.color_image_output_port().Eval(s.GetMyContextFromRoot(self.context)).data
            for s in self.sensors
        ]
        measured, _ = self.extractor.extract(*images)
        err = np.linalg.norm((measured - features(self.cams, q)).reshape(-1, 2), axis=1)
        return float(np.inf) if not np.all(np.isfinite(err)) else float(err.max())


def visibility(cams) -> float:
    """Worst LED centroid error (px; inf = an LED not found) over the checked poses."""
    renderer = _Renderer(cams)
    poses = [Q0, QG1, QG2] + [Q0 + f * (g - Q0) for g in (QG1, QG2) for f in (0.25, 0.5, 0.75)]
    worst = 0.0
    for q in poses:
        worst = max(worst, renderer.worst_centroid_error(q))
        if not np.isfinite(worst):
            break
    return worst


def default_cameras() -> list[PinholeCamera]:
    return [
        PinholeCamera.from_pose(c.width, c.height, c.focal_length_px, c.xyz, c.rpy)
        for c in DEFAULT_CAMERAS
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--key-margin", type=float, default=25.0)
    parser.add_argument("--path-margin", type=float, default=20.0)
    parser.add_argument("--render-max", type=int, default=200, help="most rigs rendered (b)")
    parser.add_argument("--visible-wanted", type=int, default=3, help="stop rendering then")
    parser.add_argument("--skip-render", action="store_true")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    started = time.perf_counter()

    cams = default_cameras()
    default = rig_metrics(cams)
    default["direct_excess_px"] = [direct_run(cams, g)["excess_px"] for g in (QG1, QG2)]
    if not args.skip_render:
        default["worst_centroid_error_px"] = visibility(cams)
    print("default rig:", json.dumps({k: np.round(v, 4).tolist() for k, v in default.items()}))

    # Variants of the direct law on the default rig.
    right_only = np.zeros(4 * len(KEY["initial"]), bool)
    right_only[2 * len(KEY["initial"]) :] = True
    variants = {}
    for name, law in (
        ("study law (gain 2, limits)", {}),
        ("no joint-velocity limits", {"limits": None}),
        ("scenarios' servo (3.75, no limits)", {"gain": CASE1.controller.gain, "limits": None}),
        ("gain 5, no limits", {"gain": 5.0, "limits": None}),
        ("right camera only", {"rows": right_only}),
        ("J at the goal, constant (true-desired)", {"jacobian_at": "desired"}),
        ("mean of J and J at the goal (true-mean)", {"jacobian_at": "mean"}),
    ):
        variants[name] = [direct_run(cams, g, law) for g in (QG1, QG2)]
        print(f"direct, {name}:", variants[name])

    rigs = []
    grid = itertools.product(range(120, 271, 15), range(-45, 86, 10), (1.0, 1.3), (0.4, 0.5))
    for az, el, dist, base in grid:
        built = convergent_rig(az, el, dist, base, args.key_margin, args.path_margin)
        if built is None:
            continue
        rig, target = built
        row = {"azimuth_deg": az, "elevation_deg": el, "distance_m": dist, "baseline_m": base,
               "fixation_point": target.round(4).tolist()}  # fmt: skip
        row.update(rig_metrics(rig))
        for at in ("current", "desired"):
            runs = [direct_run(rig, g, {"jacobian_at": at}) for g in (QG1, QG2)]
            suffix = "" if at == "current" else "_desired"
            row[f"direct_excess{suffix}_px"] = max(r["excess_px"] for r in runs)
            row[f"direct_border_margin{suffix}_px"] = min(r["border_margin_px"] for r in runs)
        rigs.append((row, rig))
    print(f"{len(rigs)} rigs; max direct excess over all: "
          f"{max(r['direct_excess_px'] for r, _ in rigs):.1f} px", file=sys.stderr)  # fmt: skip
    rigs.sort(key=lambda item: item[0]["noise_floor_goal1_rad"])
    rendered = 0
    if not args.skip_render:  # in order of the noise floor, until enough visible rigs
        for row, rig in rigs[: args.render_max]:
            row["worst_centroid_error_px"] = visibility(rig)
            rendered += 1
            found = sum(r.get("worst_centroid_error_px", np.inf) < 2.0 for r, _ in rigs)
            if found >= args.visible_wanted:
                break
    visible = [r for r, _ in rigs if r.get("worst_centroid_error_px", np.inf) < 2.0]
    summary = {
        "rigs": len(rigs),
        "best_noise_floor_goal1_rad": rigs[0][0]["noise_floor_goal1_rad"],
        "best_visible_noise_floor_goal1_rad": (
            visible[0]["noise_floor_goal1_rad"] if visible else None
        ),
        "rendered": rendered,
        "visible_rigs": visible,
        "visible": len(visible),
        "max_direct_excess_px": max(r["direct_excess_px"] for r, _ in rigs),
        "max_direct_excess_desired_px": max(r["direct_excess_desired_px"] for r, _ in rigs),
        "rigs_where_direct_leaves_the_image": sum(
            r["direct_border_margin_px"] < 0 for r, _ in rigs
        ),
        "rigs_where_direct_desired_leaves_the_image": sum(
            r["direct_border_margin_desired_px"] < 0 for r, _ in rigs
        ),
    }
    header = (
        "az   el    d    b     f   floor1  floor2  sig1  marg  path  expl  excess  exc_d  vis"
    )
    print(header)
    for row, _ in rigs[: max(40, rendered)]:
        print(
            f"{row['azimuth_deg']:3d} {row['elevation_deg']:4d} {row['distance_m']:4.1f} "
            f"{row['baseline_m']:4.1f} {row['focal_length_px']:5.0f} "
            f"{row['noise_floor_goal1_rad']:.4f}  {row['noise_floor_goal2_rad']:.4f} "
            f"{row['sigma_min_goal1_px_per_rad']:5.1f} {row['margin_key_px']:5.1f} "
            f"{row['margin_path_px']:5.1f} {row['margin_exploration_px']:5.1f} "
            f"{row['direct_excess_px']:6.1f} {row['direct_excess_desired_px']:6.1f}  "
            f"{row.get('worst_centroid_error_px', np.nan):.1f}"
        )
    print(json.dumps({k: v for k, v in summary.items() if k != "visible_rigs"}, indent=1))
    for row in visible:
        print("visible:", {k: np.round(v, 4).tolist() for k, v in row.items()})
    result = {
        "config": vars(args) | {"output": str(args.output)},
        "wall_time_s": time.perf_counter() - started,
        "default_rig": default,
        "direct_law_variants_default_rig": variants,
        "summary": summary,
        "rigs": [r for r, _ in rigs],
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
