"""What the simulator tells of a finished run from the model (ground truth, for the summary,
the status and the details; nothing of it reaches the servo): the run's details, the smallest
singular value of the exact image Jacobian at a pose, and what the task says of a joint held
at its limit."""

from __future__ import annotations

import numpy as np

from drake_ibvs.analysis import metrics
from drake_ibvs.diagram.builder import DiagramHandles
from drake_ibvs.diagram.monitor import Monitor
from drake_ibvs.station.robot import FramePositions
from drake_ibvs.systems.true_image_jacobian import TrueImageJacobian

__all__ = ["exact_singular_values", "joint_limit_note", "run_details"]


def exact_singular_values(handles: DiagramHandles, *qs: np.ndarray) -> list[float]:
    """The smallest singular value of the exact stereo image Jacobian at each q (px/rad): near
    0 the image does not fix every joint (the PUMA's wrist at q5 = 0). Ground truth, for the
    run's status only."""
    station = handles.station
    exact = TrueImageJacobian(
        station.plant, station.robot.arm, station.robot.led_frames, *station.cameras
    )
    values = []
    for q in qs:
        jacobian = exact.jacobian_at(q)
        rows = np.isfinite(jacobian).all(axis=1)
        sigma = np.linalg.svd(jacobian[rows], compute_uv=False)[-1] if rows.any() else np.nan
        values.append(float(sigma))
    return values


def joint_limit_note(handles: DiagramHandles, held: list[int]) -> str:
    """What goal_q says of the joints a limit held (ground truth, for the reason only)."""
    sc = handles.scenario
    if not held or not sc.controller.respect_joint_limits:
        return ""
    limits = np.degrees(np.asarray(handles.robot.joint_limits, dtype=float))
    margin = np.degrees(sc.controller.joint_limit_margin)
    goal = np.degrees(handles.goal_q)
    notes = []
    for j in held:
        gap = min(goal[j] - limits[j, 0], limits[j, 1] - goal[j])
        where = f"goal_q puts joint {j + 1} at {goal[j]:.1f} deg, {gap:.1f} deg inside its limits"
        if gap < margin:
            where += f", within the {margin:.1f} deg margin the servo keeps from them"
        notes.append(where)
    return "; ".join(notes)


def run_details(
    handles: DiagramHandles, context, monitor: Monitor, stopped: bool, converged: bool
) -> dict:
    """Facts about the run beyond the summary (JSON-ready)."""
    sc = handles.scenario
    planner_context = handles.planner.GetMyContextFromRoot(context)
    controller_context = handles.controller.GetMyContextFromRoot(context)
    plan = handles.planner.get_plan(planner_context)
    trajectory = handles.planner.get_trajectory(planner_context)
    if converged:
        reason = "converged"
    elif stopped:
        reason = "fov_exit"
    else:
        reason = "duration"
    details = {
        "scenario": sc.name,
        "robot": sc.robot,
        "features": sc.features.source,
        "renderer": sc.features.renderer if sc.features.source == "rendered" else None,
        "reference": sc.planner.reference,
        "jacobian": sc.jacobian,
        "noise_px": sc.features.noise_px,
        "seed": sc.features.seed,
        "respect_image_bounds": sc.features.respect_image_bounds,
        "gain": sc.controller.gain,
        "gain_at_goal": sc.controller.gain_at_goal,
        "gain_error_scale_px": sc.controller.gain_error_scale_px,
        "max_joint_velocity": sc.controller.max_joint_velocity,
        "stop_reason": reason,
        "fov_exit_time_s": monitor.fov_exit_time,
        "servo_start_s": handles.planner.get_plan_start_time(planner_context),
        "exploration_views": int(len(handles.planner.get_exploration_views(planner_context))),
        "reexplorations": handles.controller.reexploration_count(controller_context),
        "stall_reexplorations": handles.controller.stall_reexploration_count(controller_context),
    }
    # The tool pose reached (ground truth, for analysis): an arm has several joint vectors for
    # one gripper pose, so final_joint_error_rad alone can miss a reached goal.
    plant, robot = handles.plant, handles.robot
    final_q = plant.GetPositions(plant.GetMyContextFromRoot(context), robot.arm)
    kinematics = FramePositions(plant, robot)
    tool_poses = [kinematics.poses(q, [robot.tool_frame])[0] for q in (final_q, handles.goal_q)]
    distance, angle = metrics.pose_error(*(X.GetAsMatrix4() for X in tool_poses))
    details.update(
        final_q=[float(v) for v in final_q],
        final_tool_position_error_mm=1000.0 * distance,
        final_tool_rotation_error_deg=float(np.degrees(angle)),
    )
    if plan is not None:
        details.update(
            plan_method=plan.method,
            plan_kind=plan.kind,
            plan_rotation_angle_deg=float(np.degrees(plan.rotation_angle)),
            plan_reprojection_rms_px=float(plan.reprojection_rms_px),
            plan_warnings=list(plan.warnings),
        )
    if trajectory is not None:
        details["trajectory_duration_s"] = trajectory.duration
    return details
