"""How a run ended: one status from a fixed list, and a reason a person can read.

The monitor decides ``converged`` and ``fov_exit``; a run that reaches its time limit is
classed by what the servo reported over its last periods (:class:`ServoFlags`), in this
order: the arm stopped for lost features, held at a joint limit, a goal or a final pose that
is a singular pose of the arm, or a singular Jacobian, an image error that grew, else a plain
timeout. A planner failure ends the run at once.

A goal at a singular pose (the simulator's judgement from the model, ``goal_singular_value``)
does not fail a run that matches the goal image: the image fixes the gripper's pose there, not
every joint, so such a run is ``converged`` and its reason says why the joints differ from
goal_q; one that does not settle is ``singular``, and so is one that ends stuck at a singular
pose elsewhere (``final_singular_value``: the wrist driven through q5 = 0). A converged run
that waited for lost LEDs or frames says how long.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Literal, get_args

import numpy as np

from drake_ibvs.systems.ibvs_controller import WAITING_FOR_FRAMES, WAITING_FOR_POINTS

__all__ = ["STATUSES", "RunStatus", "ServoFlags", "Status", "classify"]

Status = Literal[
    "converged",
    "fov_exit",
    "lost_features",
    "joint_limit",
    "singular",
    "diverged",
    "timeout",
    "plan_failed",
]
STATUSES: tuple[str, ...] = get_args(Status)
#: A converged run whose joints end farther than this from goal_q (rad) says so.
OTHER_JOINTS_RAD = 0.1


@dataclasses.dataclass(frozen=True)
class RunStatus:
    status: str
    reason: str


@dataclasses.dataclass
class ServoFlags:
    """What the servo reported, one sample a camera period (the controller's outputs)."""

    times: list[float] = dataclasses.field(default_factory=list)
    waiting: list[int] = dataclasses.field(default_factory=list)
    joint_limit: list[bool] = dataclasses.field(default_factory=list)
    limited_joints: list[tuple[int, ...]] = dataclasses.field(default_factory=list)
    singular: list[bool] = dataclasses.field(default_factory=list)
    image_error_px: list[float] = dataclasses.field(default_factory=list)

    def record(
        self,
        t: float,
        waiting: float,
        limit: float,
        singular: float,
        error_px: float,
        limited_joints: Sequence[float] = (),
    ) -> None:
        """One sample; ``limited_joints`` (N,) 1.0 for each joint a limit held."""
        self.times.append(t)
        self.waiting.append(int(round(waiting)))
        self.joint_limit.append(limit > 0.5)
        held = np.flatnonzero(np.asarray(limited_joints, dtype=float) > 0.5)
        self.limited_joints.append(tuple(int(j) for j in held))
        self.singular.append(singular > 0.5)
        self.image_error_px.append(error_px)

    def since(self, values: list, value) -> float | None:
        """When the last unbroken run of ``value`` up to the end began (s), or None."""
        if not values or values[-1] != value:
            return None
        k = len(values) - 1
        while k > 0 and values[k - 1] == value:
            k -= 1
        return self.times[k]

    def held_joints(self) -> list[int]:
        """The joints (0-based) a limit held over the last unbroken run of ``joint_limit``."""
        held: set[int] = set()
        for limited, joints in zip(
            reversed(self.joint_limit), reversed(self.limited_joints), strict=False
        ):
            if not limited:
                break
            held.update(joints)
        return sorted(held)

    def time_waiting(self) -> float:
        """How long the arm stood waiting, over the whole run (s)."""
        times = np.asarray(self.times, dtype=float)
        steps = np.diff(times, prepend=times[:1] * 0.0)
        return float(steps[np.asarray(self.waiting) != 0].sum()) if times.size else 0.0


def classify(
    *,
    converged: bool,
    fov_exit: bool,
    fov_exit_time: float | None,
    respect_image_bounds: bool,
    sim_time: float,
    servo_start: float | None,
    flags: ServoFlags,
    plan_error: str | None = None,
    joint_error_rad: float = 0.0,
    goal_singular_value: float | None = None,
    joint_limit_note: str = "",
    final_singular_value: float | None = None,
) -> RunStatus:
    """The status and reason of a finished run (module docstring).

    ``goal_singular_value``, ``final_singular_value``: the smallest singular value of the exact
    image Jacobian at goal_q, at the final q (px/rad) when that pose is singular, else None.
    ``joint_limit_note``: what the task says of the joints held at a limit, appended to a
    ``joint_limit`` reason.
    """
    if plan_error is not None:
        return RunStatus("plan_failed", f"the planner failed at t = {sim_time:.1f} s: {plan_error}")
    singular_goal = ""
    if goal_singular_value is not None:
        singular_goal = (
            "the goal is at a singular pose of the arm (the exact image Jacobian at goal_q has a "
            f"smallest singular value of {goal_singular_value:.1f} px/rad)"
        )
    if converged:
        reason = f"converged in view at t = {sim_time:.1f} s"
        if fov_exit:  # converged only because the image bounds were not enforced
            reason = (
                f"converged at t = {sim_time:.1f} s with the image bounds ignored; a feature "
                f"left the image at t = {fov_exit_time:.1f} s"
            )
        waited = flags.time_waiting()
        if waited > 0.0:
            reason += (
                f", after waiting {waited:.1f} s with the arm stopped for lost LEDs or frames"
            )
        if singular_goal:
            reason += (
                f"; {singular_goal}: the image fixes the gripper's pose there, not every joint, "
                f"and the joints end {joint_error_rad:.2f} rad from goal_q"
            )
            if flags.since(flags.singular, True) is not None:
                reason += "; the servo's Jacobian is near singular there too (damped, bounded)"
        elif flags.since(flags.singular, True) is not None:
            reason += (
                ", at a near-singular Jacobian (the joints may differ from the goal's while "
                "the image, and so the gripper pose, matches)"
            )
        elif joint_error_rad > OTHER_JOINTS_RAD:
            reason += (
                f", with the joints {joint_error_rad:.2f} rad from goal_q: the arm matches the "
                "goal image with other joint angles (a singular or redundant wrist)"
            )
        return RunStatus("converged", reason)
    if fov_exit and respect_image_bounds:
        return RunStatus("fov_exit", f"a feature left the image at t = {fov_exit_time:.1f} s")
    if servo_start is None:
        return RunStatus("timeout", f"the servo had not started by t = {sim_time:.1f} s")
    for code, what in ((WAITING_FOR_POINTS, "fewer than the minimum of LEDs seen in an image"),
                       (WAITING_FOR_FRAMES, "no new camera frame")):  # fmt: skip
        since = flags.since(flags.waiting, code)
        if since is not None:
            return RunStatus(
                "lost_features", f"the arm stopped and waited from t = {since:.1f} s on: {what}"
            )
    since = flags.since(flags.joint_limit, True)
    if since is not None:
        held = flags.held_joints()
        joints = "a joint" if not held else "joint " + ", ".join(str(j + 1) for j in held)
        reason = f"{joints} held at its limit from t = {since:.1f} s to the end"
        if joint_limit_note:
            reason += f"; {joint_limit_note}"
        return RunStatus("joint_limit", reason)
    since = flags.since(flags.singular, True)
    if not singular_goal and final_singular_value is not None:
        singular_goal = (
            "the arm ends at a singular pose, away from the goal's (the exact image Jacobian "
            f"there has a smallest singular value of {final_singular_value:.1f} px/rad)"
        )
    if singular_goal:
        last = flags.image_error_px[-1] if flags.image_error_px else np.nan
        reason = (
            f"{singular_goal}; not settled at the time limit, t = {sim_time:.1f} s "
            f"({last:.1f} px RMS)"
        )
        if since is not None:
            reason += (
                f"; the servo's Jacobian has been near singular since t = {since:.1f} s (the "
                "damped law kept the command bounded)"
            )
        return RunStatus("singular", reason)
    if since is not None:
        return RunStatus(
            "singular",
            f"the Jacobian has been near singular since t = {since:.1f} s (the damped law "
            "kept the command bounded)",
        )
    errors = np.asarray(flags.image_error_px, dtype=float)
    times = np.asarray(flags.times, dtype=float)
    servo = errors[times >= servo_start]
    if servo.size and (not np.isfinite(servo[-1]) or servo[-1] > 2.0 * max(servo[0], 1.0)):
        return RunStatus(
            "diverged",
            f"the image error grew from {servo[0]:.1f} px at the servo start to "
            f"{servo[-1]:.1f} px at t = {sim_time:.1f} s",
        )
    last = servo[-1] if servo.size else np.nan
    return RunStatus(
        "timeout", f"not settled at the time limit, t = {sim_time:.1f} s ({last:.1f} px RMS)"
    )
