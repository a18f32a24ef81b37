"""Search for a UR5e task and camera rig on which rendered features see every LED.

Numpy only (the UR5e's DH model, the gripper's geometry read from ``models/gripper.sdf``, pinhole
cameras). Each draw (models/README.md, "UR5e task"):

* a pair of tool poses: the start knot LED near the search's reference task (``REFERENCE_Q0``,
  the earlier ``ur5e-case1`` start) and up to 0.3 m higher; a rig centre 0.8-1.2 m from the
  middle of the path in front of the arm; the goal knot 310-360 mm away along one of the
  rig's image diagonals; each approach axis pointing at the rig centre within 12 deg, the
  rolls about it 58-75 deg apart; joint vectors by Newton's method
  (``ur5e_task.inverse_kinematics``);
* kept if the elbow and the wrist stay bent and the arm above the floor along the straight
  path and at the exploration poses, and if, with two cameras +-9-14 deg about the rig centre
  aimed at the LEDs' centre and the largest focal length (10 px steps) that keeps every LED
  25 px inside both images, a ray-casting model of the gripper (:class:`GripperOcclusion`)
  hides at most 1 % of any LED's camera-facing surface and two LED centres stay >= 11 px
  apart;
* then each camera of a kept pair is turned (within +-8 deg, 1 deg steps) and the focal
  length raised as far as the 25 px margin allows, so that plain IBVS with the exact J and
  one period of feature delay (``ur5e_task``'s kinematic model) leaves the image furthest,
  and that model is run again on the final rig.

Writes ``benchmarks/results/ur5e_rig_search.json`` (every kept candidate, with its cameras as
``PinholeCameraConfig`` dicts); ``python benchmarks/ur5e_task.py --render --scenario FILE``
renders one written into a scenario. The ``ur5e-case1`` task and rig come from::

    python benchmarks/ur5e_rig_search.py --seed 22 --draws 300
"""

from __future__ import annotations

import argparse
import json
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from ur5e_task import (
    GAIN,
    PERIOD,
    exploration_poses,
    features,
    image_jacobian,
    inverse_kinematics,
    lowest_joint_height_m,
    plain_ibvs,
    screw_path,
)

from drake_ibvs.station.arms import UR5E
from drake_ibvs.station.cameras import look_at
from drake_ibvs.station.robot import (
    KNOT_LED,
    LED_POSITIONS_GRIPPER,
    LED_RADIUS,
    led_positions_from_q,
    model_path,
)
from drake_ibvs.vision.pinhole import CameraRig

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "ur5e_rig_search.json"
#: The earlier ur5e-case1 start pose: the draws' start knots lie around its knot, and Newton's
#: method starts from it.
REFERENCE_Q0 = np.array([2.7065, -1.4606, 2.2004, 0.3990, 0.6320, -2.1874])
#: The tool adapter between the flange and the palm (models/ur5e.urdf, ``tool_adapter``: a
#: cylinder of radius 25 mm, 45 mm long), as its bounding box in the flange frame.
TOOL_ADAPTER_BOX = ((0.0, 0.0, 0.0225), (0.05, 0.05, 0.045))
MARGIN_PX = 25.0
HALF_WIDTH_PX = 150.0 - MARGIN_PX  # of a 300 x 300 image, principal point 149.5
MIN_VISIBLE = 0.99
MIN_SEPARATION_PX = 11.0


def _pose_of(element: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    """(3,) position and (3, 3) rotation of an SDF ``<pose>`` (x y z roll pitch yaw)."""
    values = np.array(element.findtext("pose", "0 0 0 0 0 0").split(), dtype=float)
    return values[:3], Rotation.from_euler("xyz", values[3:]).as_matrix()


class GripperOcclusion:
    """Which part of each LED a camera sees, by casting rays against the gripper's geometry.

    The boxes of ``gripper.sdf`` (palm, fingers) and the tool adapter are boxes; the LED posts
    (cylinders of radius 2.5 mm) are chains of spheres; the LEDs are spheres of
    ``LED_RADIUS``. Rays go from 200 fixed points of each LED's surface that face the camera
    (cosine > 0.3) to the camera centre.
    """

    def __init__(self, samples: int = 200, post_spheres: int = 6) -> None:
        root = ET.parse(model_path("gripper.sdf")).getroot()
        boxes, posts = [TOOL_ADAPTER_BOX], []
        for visual in root.iter("visual"):
            position, rotation = _pose_of(visual)
            geometry = visual.find("geometry")
            if geometry.find("box") is not None:
                size = np.array(geometry.findtext("box/size").split(), dtype=float)
                boxes.append((position, size))
            elif geometry.find("cylinder") is not None:
                radius = float(geometry.findtext("cylinder/radius"))
                half = 0.5 * float(geometry.findtext("cylinder/length")) * rotation[:, 2]
                for t in np.linspace(-1.0, 1.0, post_spheres):
                    posts.append((position + t * half, radius))
        self.box_centres = np.array([b[0] for b in boxes], dtype=float)  # (B, 3)
        self.box_halves = 0.5 * np.array([b[1] for b in boxes], dtype=float)  # (B, 3)
        self.post_centres = np.array([p[0] for p in posts])  # (P, 3)
        self.post_radii = np.array([p[1] for p in posts])  # (P,)
        directions = np.random.default_rng(0).normal(size=(samples, 3))
        self.directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)

    def visible_fraction(self, camera_G: np.ndarray) -> np.ndarray:
        """(M,) fraction of each LED's camera-facing surface seen from ``camera_G`` (3,), the
        camera centre in the gripper (flange) frame."""
        fractions = np.zeros(len(LED_POSITIONS_GRIPPER))
        for i, centre in enumerate(LED_POSITIONS_GRIPPER):
            towards = camera_G - centre
            towards /= np.linalg.norm(towards)
            points = centre + 1.001 * LED_RADIUS * self.directions[self.directions @ towards > 0.3]
            rays = camera_G - points
            lengths = np.linalg.norm(rays, axis=1)
            rays /= lengths[:, None]
            fractions[i] = 1.0 - self._blocked(points, rays, lengths, i).mean()
        return fractions

    def _blocked(self, points, rays, lengths, led: int) -> np.ndarray:
        """(N,) whether the segment from each point (N, 3) along its unit ray (N, 3) to the
        camera (lengths (N,)) hits a box, a post or another LED."""
        inverse = 1.0 / np.where(np.abs(rays) < 1e-12, 1e-12, rays)
        low = (self.box_centres - self.box_halves)[None] - points[:, None]  # (N, B, 3)
        high = (self.box_centres + self.box_halves)[None] - points[:, None]
        t1, t2 = low * inverse[:, None], high * inverse[:, None]
        enter = np.minimum(t1, t2).max(axis=2)  # (N, B)
        leave = np.maximum(t1, t2).min(axis=2)
        blocked = ((leave >= np.maximum(enter, 1e-6)) & (enter < lengths[:, None])).any(axis=1)
        others = np.delete(LED_POSITIONS_GRIPPER, led, axis=0)
        centres = np.concatenate([others, self.post_centres])  # (S, 3)
        radii = np.concatenate([np.full(len(others), LED_RADIUS), self.post_radii])
        offset = centres[None] - points[:, None]  # (N, S, 3)
        along = np.einsum("nsk,nk->ns", offset, rays)
        distance2 = np.einsum("nsk,nsk->ns", offset, offset) - along**2
        return blocked | ((along > 0) & (distance2 < radii**2)).any(axis=1)


def _frame(approach: np.ndarray, roll: float) -> np.ndarray:
    """(3, 3) tool rotation with z along ``approach``, x horizontal, turned by ``roll``."""
    z = approach / np.linalg.norm(approach)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z]) @ Rotation.from_rotvec([0, 0, roll]).as_matrix()


def _tilted(rng: np.random.Generator, axis: np.ndarray, degrees: float) -> np.ndarray:
    """``axis`` (unit) turned by ``degrees`` about a random perpendicular."""
    about = rng.normal(size=3)
    about -= about @ axis * axis
    about /= np.linalg.norm(about)
    return Rotation.from_rotvec(np.radians(degrees) * about).apply(axis)


def _flange_pose(knot: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = knot - rotation @ LED_POSITIONS_GRIPPER[KNOT_LED]
    return T


def _rig(configs) -> CameraRig:
    return CameraRig([c.pinhole() for c in configs])


def draw(rng: np.random.Generator, occlusion: GripperOcclusion) -> dict | None:
    """One draw of the search (module docstring); None if it is not kept."""
    reference_knot = led_positions_from_q(REFERENCE_Q0, UR5E)[KNOT_LED]
    k0 = reference_knot + rng.uniform([-0.1, -0.1, 0.0], [0.1, 0.1, 0.3])
    azimuth, elevation = np.radians(rng.uniform(-25, 25)), np.radians(rng.uniform(-5, 25))
    distance = rng.uniform(0.8, 1.2)
    view = np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    across = np.cross([0.0, 0.0, 1.0], view)
    across /= np.linalg.norm(across)
    up = np.cross(view, across)
    diagonal = np.radians(rng.choice([45, 135, 225, 315]) + rng.uniform(-20, 20))
    length = rng.uniform(0.31, 0.36)
    move = np.cos(diagonal) * across + np.sin(diagonal) * up + rng.uniform(-0.3, 0.3) * view
    k1 = k0 + length * move / np.linalg.norm(move)
    rig_centre = 0.5 * (k0 + k1) + distance * view
    z0 = _tilted(rng, (rig_centre - k0) / np.linalg.norm(rig_centre - k0), rng.uniform(0, 12))
    z1 = _tilted(rng, (rig_centre - k1) / np.linalg.norm(rig_centre - k1), rng.uniform(0, 12))
    roll0 = rng.uniform(-np.pi, np.pi)
    roll1 = roll0 + rng.choice([-1, 1]) * np.radians(rng.uniform(58, 75))
    R0, R1 = _frame(z0, roll0), _frame(z1, roll1)
    rotation_deg = float(np.degrees(Rotation.from_matrix(R1 @ R0.T).magnitude()))
    if rotation_deg < 61:
        return None
    try:
        q0 = inverse_kinematics(_flange_pose(k0, R0), REFERENCE_Q0)
        q1 = inverse_kinematics(_flange_pose(k1, R1), q0)
        q0 = (q0 + np.pi) % (2 * np.pi) - np.pi
        q1 = q1 - 2 * np.pi * np.round((q1 - q0) / (2 * np.pi))
        if (
            min(abs(np.sin(q0[2])), abs(np.sin(q1[2])), abs(np.sin(q0[4])), abs(np.sin(q1[4])))
            < 0.55
        ):
            return None
        _, qs = screw_path(q0, q1, 20)
    except (RuntimeError, np.linalg.LinAlgError):
        return None
    bent = min(np.abs(np.sin(qs[:, 2])).min(), np.abs(np.sin(qs[:, 4])).min())
    if np.abs(qs[-1] - q1).max() > 1e-6 or bent < 0.4 or np.abs(np.diff(qs, axis=0)).max() > 0.3:
        return None
    explored = exploration_poses(q0)
    if lowest_joint_height_m(np.array([*qs, *explored])) < 0.12:
        return None
    poses = [qs[2 * k] for k in range(11)] + explored
    leds = np.array([led_positions_from_q(q, UR5E) for q in poses])  # (K, M, 3)
    centre = 0.5 * (leds.reshape(-1, 3).min(axis=0) + leds.reshape(-1, 3).max(axis=0))
    towards = rig_centre - centre
    reach = np.linalg.norm(towards)
    towards /= reach
    side = np.cross([0.0, 0.0, 1.0], towards)
    side /= np.linalg.norm(side)
    half = np.radians(rng.uniform(9, 14))
    eyes = [
        centre + reach * (np.cos(half) * towards + sign * np.sin(half) * side) for sign in (-1, 1)
    ]
    unit = _rig([look_at(n, e, centre, 1.0) for n, e in zip(("left", "right"), eyes, strict=True)])
    uv, depth = unit.project(leds.reshape(-1, 3))
    if np.any(depth < 0.2):
        return None
    focal = np.floor(HALF_WIDTH_PX / np.abs(uv - 149.5).max() / 10) * 10
    uv = ((uv - 149.5) * focal).reshape(2, len(poses), -1, 2)
    pairs = np.triu_indices(leds.shape[1], 1)
    separation = np.linalg.norm(uv[:, :, pairs[0]] - uv[:, :, pairs[1]], axis=-1).min()
    if separation < MIN_SEPARATION_PX:
        return None
    visible = 1.0
    for q in poses:
        T = UR5E.forward_kinematics(q)
        for eye in eyes:
            visible = min(visible, occlusion.visible_fraction(T[:3, :3].T @ (eye - T[:3, 3])).min())
        if visible < MIN_VISIBLE:
            return None
    return {
        "initial_q": q0.tolist(),
        "goal_q": q1.tolist(),
        "knot_translation_mm": 1e3 * float(np.linalg.norm(k1 - k0)),
        "rotation_deg": rotation_deg,
        "min_abs_sin_q3_q5": float(bent),
        "led_centre": centre.tolist(),
        "eyes": [e.tolist() for e in eyes],
        "half_vergence_deg": float(np.degrees(half)),
        "focal_length_px": float(focal),
        "min_visible_fraction": float(visible),
        "min_led_separation_px": float(separation),
    }


def delayed_ibvs_path(cameras: CameraRig, q0, q1, duration: float = 6.0) -> np.ndarray:
    """(K, 6) joint vectors of plain IBVS, exact J, features one period late."""
    s_goal = features(cameras, q1)
    q = np.asarray(q0, float)
    previous, path = features(cameras, q), [q.copy()]
    for _ in range(int(round(duration / PERIOD))):
        current = features(cameras, q)
        q = q - GAIN * PERIOD * np.linalg.pinv(image_jacobian(cameras, q)) @ (previous - s_goal)
        previous = current
        path.append(q.copy())
    return np.array(path)


def aim(candidate: dict, degrees: float = 8.0, focal_steps=range(-60, 100, 10)) -> dict:
    """Turn each camera and raise fx (module docstring); the final rig and its plain IBVS."""
    q0, q1 = np.array(candidate["initial_q"]), np.array(candidate["goal_q"])
    centre, eyes = np.array(candidate["led_centre"]), [np.array(e) for e in candidate["eyes"]]
    names = ("left", "right")
    start = _rig(
        [
            look_at(n, e, centre, candidate["focal_length_px"])
            for n, e in zip(names, eyes, strict=True)
        ]
    )
    delayed = np.array([led_positions_from_q(q, UR5E) for q in delayed_ibvs_path(start, q0, q1)])
    _, qs = screw_path(q0, q1, 30)
    task = np.array([led_positions_from_q(q, UR5E) for q in [*qs, *exploration_poses(q0)]])
    task, delayed = task.reshape(-1, 3), delayed.reshape(-1, 3)
    offsets = np.radians(np.arange(-degrees, degrees + 0.01, 1.0))
    best = None
    for step in focal_steps:
        focal = candidate["focal_length_px"] + step
        chosen = []
        for name, eye in zip(names, eyes, strict=True):
            R = look_at(name, eye, centre, focal).X_WC().rotation().matrix()
            options = []
            for a in offsets:
                for b in offsets:
                    camera = look_at(name, eye, eye + R @ [np.tan(a), np.tan(b), 1.0], focal)
                    if np.abs(camera.project(task) - 149.5).max() <= HALF_WIDTH_PX:
                        options.append(
                            (np.abs(camera.project(delayed) - 149.5).max() - 150.0, camera)
                        )
            if not options:
                break
            chosen.append(max(options, key=lambda option: option[0]))
        if len(chosen) < 2:
            continue
        overshoot = max(option[0] for option in chosen)
        score = (overshoot > 15.0, focal)
        if best is None or score > best[0]:
            best = (score, [option[1] for option in chosen])
    cameras = best[1]
    return {
        "cameras": [c.as_dict() for c in cameras],
        "plain_ibvs_delayed": plain_ibvs(_rig(cameras), q0, q1, 1, 6.0),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=22)
    parser.add_argument("--draws", type=int, default=300)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    started = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    occlusion = GripperOcclusion()
    kept = []
    for index in range(args.draws):
        candidate = draw(rng, occlusion)
        if candidate is not None:
            candidate = {"draw": index, **candidate, **aim(candidate)}
            kept.append(candidate)
            print(
                json.dumps({k: candidate[k] for k in ("draw", "initial_q", "goal_q")}), flush=True
            )
    result = {
        "seed": args.seed,
        "draws": args.draws,
        "kept": kept,
        "wall_time_s": time.perf_counter() - started,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
