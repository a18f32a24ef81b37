"""Run one servoing task: build the diagram, simulate, judge and (optionally) write the results.

The Simulator advances one camera period at a time; between periods a monitor (plain Python,
outside the diagram, so the loop pays for it once per period, not once per plant step) checks

* **field of view**: the true projections of the LED centres (ground truth, the simulator's
  own judgement, never fed back) must lie in both images. When one leaves, the run stops as
  failed with ``fov_exit`` true — unless the image bounds are ignored (the paper's simulation
  convention), in which case ``fov_exit`` still reports that it happened and the run goes on;
* **convergence**, once the reference has reached the goal (the end of the planned trajectory;
  for the "direct" reference, the servo start): over the last ``convergence_hold_time``
  seconds, every measured RMS image error |s - s_goal| is below
  ``convergence_tolerance_px`` and the mean joint speed |q(t) - q(t - hold)| / hold of every
  joint is below ``convergence_joint_speed``. The *mean* speed over the window, because the
  instantaneous speed at rest carries the servo's response to the pixel noise (with the
  paper's U[-3, 3] px, 0.05-0.2 rad/s on the wrist even with the exact Jacobian) while the
  arm stays put.

Summary keys (exactly): ``converged``, ``fov_exit``, ``final_image_error_px`` (RMS of the last
measured s - s_goal over the coordinates seen), ``final_joint_error_rad`` (max |q - q_goal| at
the end), ``max_path_deviation_mm`` (distance of the knot LED from the straight segment between
its initial and goal positions, max over the logged samples from the servo start on — the
exploration wiggles before it are not part of the path; computed from the model after the run,
for analysis only), ``sim_time_s``, ``wall_time_s`` (the simulation loop, build excluded).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import deque
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from drake_ibvs.analysis import metrics, plots
from drake_ibvs.diagram.builder import DiagramHandles, build_diagram
from drake_ibvs.diagram.meshcat_drawing import draw_knot_paths
from drake_ibvs.diagram.robot import LED_COLORS
from drake_ibvs.diagram.scenario import Scenario, dump_scenario, load_scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.vision.pinhole import CameraRig

__all__ = ["SUMMARY_KEYS", "SimulationLogs", "SimulationSummary", "simulate"]

#: The keys of :meth:`SimulationSummary.to_dict`, in order.
SUMMARY_KEYS = (
    "converged",
    "fov_exit",
    "final_image_error_px",
    "final_joint_error_rad",
    "max_path_deviation_mm",
    "sim_time_s",
    "wall_time_s",
)


@dataclasses.dataclass
class SimulationLogs:
    """What the loggers recorded (camera period), plus the plan, for analysis and plots.

    Attributes:
        times: (K,) s.
        features: (K, 4M) measured s (px, NaN where not seen); the sample shown at time t was
            taken one period earlier (the feature systems' state output).
        reference: (K, 4M) s*(t) (px; NaN before the servo starts).
        q: (K, 6) joint positions (rad).
        goal_features: (4M,) the goal image.
        planned_path: (P, 4M) the planned image path (dense table), or None ("direct").
        knot_positions: (K, 3) world knot-LED positions from the model at the logged q (m).
        servo_start: the planner's t0 (s), or None if the servo never started.
    """

    times: np.ndarray
    features: np.ndarray
    reference: np.ndarray
    q: np.ndarray
    goal_features: np.ndarray
    planned_path: np.ndarray | None
    knot_positions: np.ndarray
    servo_start: float | None


@dataclasses.dataclass
class SimulationSummary:
    """The result of :func:`simulate`; :meth:`to_dict` has exactly :data:`SUMMARY_KEYS`.

    ``details`` (stop reason, options, plan facts) and ``logs`` are extras for callers; they
    are not part of the summary JSON.
    """

    converged: bool
    fov_exit: bool
    final_image_error_px: float
    final_joint_error_rad: float
    max_path_deviation_mm: float
    sim_time_s: float
    wall_time_s: float
    details: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)
    logs: SimulationLogs | None = dataclasses.field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """The summary as JSON-ready values (NaN becomes None)."""
        out: dict = {}
        for key in SUMMARY_KEYS:
            value = getattr(self, key)
            if isinstance(value, bool | np.bool_):
                out[key] = bool(value)
            else:
                value = float(value)
                out[key] = value if np.isfinite(value) else None
        return out

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text."""
        return json.dumps(self.to_dict(), indent=2)


class _Monitor:
    """Field-of-view and convergence checks between camera periods (module docstring)."""

    def __init__(self, handles: DiagramHandles, context) -> None:
        self._h = handles
        sc = handles.scenario
        self._plant_context = handles.plant.GetMyContextFromRoot(context)
        self._features_context = handles.features.GetMyContextFromRoot(context)
        self._planner_context = handles.planner.GetMyContextFromRoot(context)
        self._features_port = handles.features.GetOutputPort("features")
        self._body = handles.plant.get_body(handles.robot.led_frames[0].body().index())
        self._p_BL = np.array(
            [f.GetFixedPoseInBodyFrame().translation() for f in handles.robot.led_frames]
        )
        self._rig = CameraRig(handles.cameras)
        self._tolerance = sc.simulation.convergence_tolerance_px
        self._speed = sc.simulation.convergence_joint_speed
        self._hold = sc.simulation.convergence_hold_time
        self._window: deque[tuple[float, float, np.ndarray]] = deque()
        self.fov_exit = False
        self.fov_exit_time: float | None = None

    def leds_in_view(self) -> bool:
        """Whether every true LED projection is in both images now."""
        X_WB = self._h.plant.EvalBodyPoseInWorld(self._plant_context, self._body).GetAsMatrix4()
        uv, _ = self._rig.project(self._p_BL @ X_WB[:3, :3].T + X_WB[:3, 3])
        return bool(self._rig.in_image(uv).all())

    def check(self, t: float) -> bool:
        """Update the checks at time t; True when the run should stop."""
        h = self._h
        if not self.leds_in_view():
            if not self.fov_exit:
                self.fov_exit, self.fov_exit_time = True, t
            if h.scenario.features.respect_image_bounds:
                return True
        t0 = h.planner.get_plan_start_time(self._planner_context)
        if t0 is None:
            return False
        trajectory = h.planner.get_trajectory(self._planner_context)
        if trajectory is not None:
            if h.planner.get_trajectory_time(self._planner_context) < trajectory.t_end - 1e-9:
                return False  # the reference is not at the goal yet
        s = self._features_port.Eval(self._features_context)
        error = metrics.image_error_rms(s, h.goal_features) if np.all(np.isfinite(s)) else np.inf
        q = h.plant.GetPositions(self._plant_context, h.robot.arm).copy()
        self._window.append((t, error, q))
        while self._window and self._window[0][0] < t - self._hold - 1e-9:
            self._window.popleft()
        t_first, _, q_first = self._window[0]
        if t - t_first < self._hold - 1e-9:
            return False
        errors_ok = all(e < self._tolerance for _, e, _ in self._window)
        speed = np.max(np.abs(q - q_first)) / max(t - t_first, 1e-9)
        return bool(errors_ok and speed < self._speed)


def _logs(handles: DiagramHandles, context) -> SimulationLogs:
    """Read the loggers and compute the knot-LED path from the model (analysis only)."""
    data = {}
    times = None
    for name in ("features", "reference", "q"):
        log = handles.loggers[name].FindLog(context)
        data[name] = log.data().T.copy()
        times = log.sample_times().copy()
    planner_context = handles.planner.GetMyContextFromRoot(context)
    trajectory = handles.planner.get_trajectory(planner_context)
    plant, robot = handles.plant, handles.robot
    knot_frame = robot.led_frames[handles.scenario.planner.knot_index]
    scratch = plant.CreateDefaultContext()
    world = plant.world_frame()
    knots = np.empty((len(times), 3))
    for k, q in enumerate(data["q"]):
        plant.SetPositions(scratch, robot.arm, q)
        knots[k] = plant.CalcRelativeTransform(scratch, world, knot_frame).translation()
    return SimulationLogs(
        times=times,
        features=data["features"],
        reference=data["reference"],
        q=data["q"],
        goal_features=handles.goal_features.copy(),
        planned_path=None if trajectory is None else trajectory.samples,
        knot_positions=knots,
        servo_start=handles.planner.get_plan_start_time(planner_context),
    )


def _knot_endpoints(handles: DiagramHandles) -> tuple[np.ndarray, np.ndarray]:
    """World knot-LED positions at initial_q and goal_q (m)."""
    plant, robot = handles.plant, handles.robot
    frame = robot.led_frames[handles.scenario.planner.knot_index]
    scratch = plant.CreateDefaultContext()
    out = []
    for q in (handles.initial_q, handles.goal_q):
        plant.SetPositions(scratch, robot.arm, q)
        out.append(plant.CalcRelativeTransform(scratch, plant.world_frame(), frame).translation())
    return out[0], out[1]


def simulate(
    scenario: Scenario | str | Path,
    *,
    features: str | None = None,
    renderer: str | None = None,
    reference: str | None = None,
    jacobian: str | None = None,
    seed: int | None = None,
    noise_px: float | None = None,
    ignore_image_bounds: bool = False,
    duration: float | None = None,
    output_dir: str | Path | None = None,
    meshcat: Meshcat | None = None,
    realtime_rate: float = 0.0,
) -> SimulationSummary:
    """Simulate one task to ``scenario.simulation.duration`` (or ``duration``) or convergence.

    Args:
        scenario: a :class:`Scenario`, a built-in name or a YAML path.
        features, renderer, reference, jacobian, seed, noise_px, ignore_image_bounds: build
            options
            (:func:`drake_ibvs.diagram.builder.build_diagram`; None = the scenario's).
        duration: simulated time limit (s), overriding the scenario's.
        output_dir: write summary.json, details.json, image_tracks_left/right.png,
            image_error.png, joint_errors.png and replay.html (Meshcat ``StaticHtml``) there.
        meshcat: visualise live in this Meshcat (and record the replay). With ``output_dir``
            and no ``meshcat`` a Meshcat is created for the recording.
        realtime_rate: pace the simulation (1.0 = real time, for watching it live); 0 = as
            fast as possible.

    Returns:
        The summary (module docstring); ``details`` and ``logs`` carry more.

    Raises:
        DrakeIbvsError: a bad scenario or option, or a planner failure during the run.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if duration is not None:
        if not (np.isfinite(duration) and duration > 0):
            raise DrakeIbvsError(f"--duration must be > 0 s, got {duration}.")
        scenario = scenario.replace(
            simulation=dataclasses.replace(scenario.simulation, duration=float(duration))
        )
    output = None if output_dir is None else Path(output_dir)
    if output is not None:
        output.mkdir(parents=True, exist_ok=True)
        if meshcat is None:
            meshcat = Meshcat()
    diagram, handles = build_diagram(
        scenario,
        features=features,
        renderer=renderer,
        reference=reference,
        jacobian=jacobian,
        seed=seed,
        noise_px=noise_px,
        ignore_image_bounds=ignore_image_bounds,
        meshcat=meshcat,
    )
    sc = handles.scenario
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(max(float(realtime_rate), 0.0))
    context = simulator.get_mutable_context()
    simulator.Initialize()
    if handles.visualizer is not None:
        handles.visualizer.StartRecording()
    monitor = _Monitor(handles, context)
    period = sc.camera_period
    end = sc.simulation.duration
    steps = int(np.ceil(end / period - 1e-9))
    converged = stopped = False
    wall = time.perf_counter()
    for k in range(1, steps + 1):
        simulator.AdvanceTo(min(k * period, end))
        if monitor.check(context.get_time()):
            converged = not (monitor.fov_exit and sc.features.respect_image_bounds)
            stopped = True
            break
    wall = time.perf_counter() - wall
    if handles.visualizer is not None:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()

    plant_context = handles.plant.GetMyContextFromRoot(context)
    s_end = handles.features.GetOutputPort("features").Eval(
        handles.features.GetMyContextFromRoot(context)
    )
    q_end = handles.plant.GetPositions(plant_context, handles.robot.arm)
    logs = _logs(handles, context)
    start, goal = _knot_endpoints(handles)
    deviation = np.nan
    if logs.servo_start is not None:
        servo = logs.times >= logs.servo_start - 1e-9
        if servo.any():
            deviation = 1000.0 * float(
                np.max(metrics.segment_distance(logs.knot_positions[servo], start, goal))
            )
    summary = SimulationSummary(
        converged=bool(converged),
        fov_exit=bool(monitor.fov_exit),
        final_image_error_px=metrics.image_error_rms(s_end, handles.goal_features),
        final_joint_error_rad=metrics.max_joint_error(q_end, handles.goal_q),
        max_path_deviation_mm=deviation,
        sim_time_s=float(context.get_time()),
        wall_time_s=float(wall),
        logs=logs,
    )
    summary.details = _details(handles, context, monitor, stopped, converged)
    if meshcat is not None:
        path = None
        if logs.servo_start is not None:
            path = logs.knot_positions[logs.times >= logs.servo_start - 1e-9]
        draw_knot_paths(meshcat, path, start, goal)
    if output is not None:
        write_outputs(output, summary, handles, meshcat)
    return summary


def _details(handles: DiagramHandles, context, monitor: _Monitor, stopped: bool, converged: bool):
    """Facts about the run beyond the summary (JSON-ready)."""
    sc = handles.scenario
    planner_context = handles.planner.GetMyContextFromRoot(context)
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
        "features": sc.features.source,
        "renderer": sc.features.renderer if sc.features.source == "rendered" else None,
        "reference": sc.planner.reference,
        "jacobian": sc.jacobian,
        "noise_px": sc.features.noise_px,
        "seed": sc.features.seed,
        "respect_image_bounds": sc.features.respect_image_bounds,
        "gain": sc.controller.gain,
        "gain_at_goal": sc.controller.gain_at_goal or None,
        "gain_error_scale_px": sc.controller.gain_error_scale_px,
        "max_joint_velocity": list(sc.controller.max_joint_velocity) or None,
        "stop_reason": reason,
        "fov_exit_time_s": monitor.fov_exit_time,
        "servo_start_s": handles.planner.get_plan_start_time(planner_context),
        "exploration_views": int(len(handles.planner.get_exploration_views(planner_context))),
        "reexplorations": handles.controller.reexploration_count(
            handles.controller.GetMyContextFromRoot(context)
        ),
    }
    # The tool pose reached (ground truth, for analysis): the PUMA has several joint vectors
    # for one gripper pose, so final_joint_error_rad alone can miss a reached goal.
    plant, robot = handles.plant, handles.robot
    final_q = plant.GetPositions(plant.GetMyContextFromRoot(context), robot.arm)
    scratch = plant.CreateDefaultContext()
    tool_poses = []
    for q in (final_q, handles.goal_q):
        plant.SetPositions(scratch, robot.arm, q)
        tool_poses.append(
            plant.CalcRelativeTransform(scratch, plant.world_frame(), robot.tool_frame)
        )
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


def write_outputs(
    output: Path, summary: SimulationSummary, handles: DiagramHandles, meshcat: Meshcat | None
) -> None:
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
