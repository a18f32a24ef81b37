"""Random servoing tasks like the paper's: large pose discrepancy, the gripper in view.

:func:`random_task` draws an initial and a goal arm pose near the paper's (each joint within
``joint_spread_rad`` of ``paper-case1``'s initial pose and of one of the two paper goals) and
keeps the first pair that makes a task of the paper's kind, judged with the true model (the
task's specification, like the scenarios' goal image; nothing of it reaches the servo):

* every LED is in both images, ``margin_px`` inside the border, at the initial pose, at each
  pose of the exploratory motions (every joint out by +-``amplitude_rad``) and along the ideal
  straight path between the two gripper poses (the knot LED on the segment, the orientation
  on the geodesic: the path the planner synthesises, docs/design.md §2), so a perfect planned run
  could stay in view;
* the gripper moves at least ``min_distance_m`` (the LED centroid) and turns at least
  ``min_rotation_deg`` (the flange), like the paper's 366 mm / 71 deg and 384 mm / 90 deg;
* the wrist is bent by at least ``min_wrist_bend_deg`` (|q5|) at both poses: at q5 = 0 joints
  4 and 6 turn about one axis, a gripper pose has a continuum of joint vectors, and a run
  that reaches the goal pose can end a radian away from ``goal_q`` in joints 4 and 6.

The projected features do not model occlusion (neither did the paper's simulation), so
these are tasks for ``features="projected"``; rendered images may hide an LED behind the
gripper in some of them.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_ibvs.analysis.metrics import pose_error
from drake_ibvs.diagram.scenario import Scenario, load_scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.arms import arm_named
from drake_ibvs.station.cameras import rig_cameras
from drake_ibvs.station.robot import (
    led_positions_at_poses,
    led_positions_from_q,
    straight_path_poses,
)
from drake_ibvs.vision.pinhole import CameraRig

__all__ = ["TaskSampling", "load_task", "random_task", "task_names"]

#: Per arm, the built-in scenarios whose poses centre the draws: the first one's initial pose
#: and every one's goal pose; the first is the default base of the task.
TASK_FAMILIES: dict[str, tuple[str, ...]] = {
    "puma560": ("paper-case1", "paper-case2"),
    "ur5e": ("ur5e-case1",),
}


@dataclass(frozen=True)
class TaskSampling:
    """How :func:`random_task` draws and accepts a task (module docstring).

    Attributes:
        joint_spread_rad: half-width of the uniform draw of each joint around the paper's poses.
        min_distance_m: smallest move of the LED centroid.
        min_rotation_deg: smallest rotation of the flange.
        margin_px: every LED this far inside both images along the way.
        min_wrist_bend_deg: smallest |q5| at the initial and the goal pose.
        path_samples: poses checked along the ideal straight path.
        max_tries: draws before giving up.
    """

    joint_spread_rad: float = 0.5
    min_distance_m: float = 0.25
    min_rotation_deg: float = 45.0
    margin_px: float = 15.0
    min_wrist_bend_deg: float = 15.0
    path_samples: int = 11
    max_tries: int = 20_000

    def __post_init__(self) -> None:
        if not (np.isfinite(self.joint_spread_rad) and self.joint_spread_rad > 0):
            raise DrakeIbvsError(
                f"TaskSampling.joint_spread_rad must be > 0, got {self.joint_spread_rad}."
            )
        for name in ("min_distance_m", "min_rotation_deg", "margin_px", "min_wrist_bend_deg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise DrakeIbvsError(f"TaskSampling.{name} must be finite and >= 0, got {value}.")
        if int(self.path_samples) != self.path_samples or self.path_samples < 2:
            raise DrakeIbvsError(
                f"TaskSampling.path_samples must be an integer >= 2, got {self.path_samples}."
            )
        if int(self.max_tries) != self.max_tries or self.max_tries < 1:
            raise DrakeIbvsError(
                f"TaskSampling.max_tries must be an integer >= 1, got {self.max_tries}."
            )


def _in_view(rig: CameraRig, points_W: np.ndarray, margin_px: float) -> bool:
    """Whether every point (..., 3) projects margin_px inside every image of the rig."""
    uv, _ = rig.project(points_W.reshape(-1, 3))
    return bool(rig.in_image(uv, margin_px).all())


@functools.cache
def _centre_poses(robot: str) -> tuple[np.ndarray, ...]:
    """(1 + G, 6): the family's initial pose and its G goal poses, the centres of the draws."""
    cases = [load_scenario(name) for name in _family(robot)]
    poses = (cases[0].initial_q, *(case.goal_q for case in cases))
    return tuple(np.asarray(q, dtype=float) for q in poses)


def _family(robot: str) -> tuple[str, ...]:
    if robot not in TASK_FAMILIES:
        raise DrakeIbvsError(
            f"random tasks exist for the robots {sorted(TASK_FAMILIES)}, not {robot!r}."
        )
    return TASK_FAMILIES[robot]


def random_task(
    seed: int, base: Scenario | None = None, sampling: TaskSampling = TaskSampling()
) -> Scenario:
    """A scenario like ``base`` (default ``paper-case1``) with a random task (module docstring).

    Args:
        seed: the task's seed (non-negative integer); the same seed gives the same task. The
            scenario's noise seed is set to it too.
        base: the scenario whose cameras, servo and settings the task keeps.
        sampling: how the poses are drawn and accepted.

    Returns:
        The scenario, named ``random-<seed>``.

    Raises:
        DrakeIbvsError: a bad seed, or no acceptable pair in ``sampling.max_tries`` draws.
    """
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise DrakeIbvsError(f"random_task: seed must be a non-negative integer, got {seed!r}.")
    base = load_scenario(_family("puma560")[0]) if base is None else base
    rng = np.random.default_rng([int(seed), 20031])
    rig = CameraRig(rig_cameras(base.robot, base.cameras))
    centres = _centre_poses(base.robot)
    arm = arm_named(base.robot)
    amplitude = base.exploration.amplitude_rad
    knot = base.planner.knot_index
    fractions = np.linspace(0.0, 1.0, sampling.path_samples)
    spread = sampling.joint_spread_rad
    for _ in range(sampling.max_tries):
        q0 = centres[0] + rng.uniform(-spread, spread, 6)
        q1 = centres[1 + rng.integers(len(centres) - 1)] + rng.uniform(-spread, spread, 6)
        if min(abs(q0[4]), abs(q1[4])) < np.radians(sampling.min_wrist_bend_deg):
            continue
        leds0, leds1 = led_positions_from_q(q0, arm), led_positions_from_q(q1, arm)
        distance = np.linalg.norm(leds0.mean(axis=0) - leds1.mean(axis=0))
        T0, T1 = arm.forward_kinematics(q0), arm.forward_kinematics(q1)
        angle = np.degrees(pose_error(T0, T1)[1])
        if distance < sampling.min_distance_m or angle < sampling.min_rotation_deg:
            continue
        path = led_positions_at_poses(straight_path_poses(arm, q0, q1, fractions, knot))
        if not _in_view(rig, path, sampling.margin_px):
            continue
        explored = [
            led_positions_from_q(q0 + sign * amplitude * np.eye(6)[j], arm)
            for j in range(6)
            for sign in (1.0, -1.0)
        ]
        if not _in_view(rig, np.stack(explored), sampling.margin_px):
            continue
        prefix = "random" if base.robot == "puma560" else f"{base.robot}-random"
        return base.replace(
            name=f"{prefix}-{int(seed)}",
            description=(
                f"random task {int(seed)}: the gripper moves {1000 * distance:.0f} mm and "
                f"turns {angle:.0f} deg"
            ),
            initial_q=[float(v) for v in q0],
            goal_q=[float(v) for v in q1],
            features=dataclasses.replace(base.features, seed=int(seed)),
        ).validate()
    raise DrakeIbvsError(
        f"random_task: no task in {sampling.max_tries} draws met the sampling's constraints "
        f"({sampling}); widen joint_spread_rad or relax the margins."
    )


_RANDOM = re.compile(r"random-(0|[1-9]\d*)")
_RANDOM_RANGE = re.compile(r"random-(0|[1-9]\d*):(0|[1-9]\d*)")


def _is_random_name(name: str) -> bool:
    """Whether ``name`` is to be read as random-N (or a malformed one): it starts with
    ``random-``, is not a YAML file name and no file of that name exists."""
    return (
        name.startswith("random-")
        and not name.endswith((".yaml", ".yml"))
        and not Path(name).is_file()
    )


def load_task(name: str, robot: str = "puma560") -> Scenario:
    """A built-in scenario (``paper-case1``), a random task ``random-N`` (:func:`random_task`
    on ``robot``'s task family) or a scenario YAML file (as
    :func:`~drake_ibvs.diagram.scenario.load_scenario`; a file named like a random task is
    read as the file).

    Raises:
        DrakeIbvsError: an unknown name, a malformed ``random-N`` or a bad YAML file.
    """
    if _is_random_name(name):
        match = _RANDOM.fullmatch(name)
        if match is None:
            raise DrakeIbvsError(
                f"scenario {name!r}: a random task is random-N, N a seed >= 0 without leading "
                "zeros (drake-ibvs compare also takes ranges random-A:B)."
            )
        return random_task(int(match.group(1)), load_scenario(_family(robot)[0]))
    return load_scenario(name)


def task_names(specs: Sequence[str]) -> list[str]:
    """The task names of ``specs``, with each range ``random-A:B`` written out as
    ``random-A`` ... ``random-(B-1)`` (Python's half-open range); other names as given.

    Raises:
        DrakeIbvsError: an empty range (B <= A).
    """
    names: list[str] = []
    for spec in specs:
        match = _RANDOM_RANGE.fullmatch(spec) if _is_random_name(spec) else None
        if match is None:
            names.append(spec)
            continue
        first, stop = int(match.group(1)), int(match.group(2))
        if stop <= first:
            raise DrakeIbvsError(
                f"task range {spec!r} is empty: random-A:B runs tasks A .. B-1, so B > A."
            )
        names.extend(f"random-{i}" for i in range(first, stop))
    return names
