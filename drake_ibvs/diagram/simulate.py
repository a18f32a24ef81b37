"""Run one servoing task: build the diagram, simulate, judge and (optionally) write the results.

The Simulator advances one camera period at a time; between periods the
:class:`~drake_ibvs.diagram.monitor.Monitor` checks the field of view and convergence.

Summary keys (exactly): ``converged``, ``fov_exit``, ``final_image_error_px`` (RMS of the last
measured s - s_goal over the coordinates seen), ``final_joint_error_rad`` (max |q - q_goal| at
the end), ``max_path_deviation_mm`` (distance of the knot LED from the straight segment between
its initial and goal positions, max over the logged samples from the servo start on; the
exploration wiggles before it are not part of the path; computed from the model after the run,
for analysis only), ``sim_time_s``, ``wall_time_s`` (the simulation loop, build excluded),
``status`` and ``reason`` (how the run ended, :mod:`~drake_ibvs.diagram.status`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from drake_ibvs.analysis import metrics
from drake_ibvs.diagram import run_facts
from drake_ibvs.diagram.builder import DiagramHandles, build_diagram
from drake_ibvs.diagram.logging import read_logs
from drake_ibvs.diagram.meshcat_drawing import draw_knot_paths
from drake_ibvs.diagram.monitor import Monitor
from drake_ibvs.diagram.outputs import write_outputs
from drake_ibvs.diagram.results import SUMMARY_KEYS, SimulationLogs, SimulationSummary
from drake_ibvs.diagram.scenario import Scenario, load_scenario
from drake_ibvs.diagram.status import ServoFlags, classify
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.station.robot import FramePositions

__all__ = ["SUMMARY_KEYS", "SimulationLogs", "SimulationSummary", "simulate"]


def _logs(handles: DiagramHandles, context) -> SimulationLogs:
    """Read the loggers and compute the knot-LED path from the model (analysis only)."""
    times, data = read_logs(handles.loggers, context)
    planner_context = handles.planner.GetMyContextFromRoot(context)
    trajectory = handles.planner.get_trajectory(planner_context)
    knot_frame = handles.robot.led_frames[handles.scenario.planner.knot_index]
    return SimulationLogs(
        times=times,
        features=data["features"],
        reference=data["reference"],
        q=data["q"],
        goal_features=handles.goal_features.copy(),
        planned_path=None if trajectory is None else trajectory.samples,
        knot_positions=FramePositions(handles.plant, handles.robot).path(data["q"], knot_frame),
        servo_start=handles.planner.get_plan_start_time(planner_context),
    )


def simulate(
    scenario: Scenario | str | Path,
    *,
    overrides: str | dict | None = None,
    duration: float | None = None,
    output_dir: str | Path | None = None,
    meshcat: Meshcat | None = None,
    realtime_rate: float = 0.0,
) -> SimulationSummary:
    """Simulate one task to ``scenario.simulation.duration`` (or ``duration``) or convergence.

    Args:
        scenario: a :class:`Scenario`, a built-in name or a YAML path.
        overrides: scenario overrides, YAML text or a dict (:meth:`Scenario.with_overrides`),
            e.g. ``{"planner": {"reference": "direct"}, "jacobian": "true"}``.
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
        DrakeIbvsError: a bad scenario or option, an output folder that cannot be written, or
            a planner failure during the run.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    scenario = scenario.with_overrides(overrides)
    if duration is not None:
        if not (np.isfinite(duration) and duration > 0):
            raise DrakeIbvsError(f"--duration must be > 0 s, got {duration}.")
        scenario = scenario.with_overrides({"simulation": {"duration": float(duration)}})
    output = None if output_dir is None else _output_folder(Path(output_dir))
    if output is not None and meshcat is None:
        meshcat = Meshcat()
    diagram, handles = build_diagram(scenario, meshcat=meshcat)
    sc = handles.scenario
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(max(float(realtime_rate), 0.0))
    context = simulator.get_mutable_context()
    simulator.Initialize()
    if handles.visualizer is not None:
        handles.visualizer.StartRecording()
    monitor = Monitor(handles, context)
    period = sc.camera_period
    end = sc.simulation.duration
    steps = int(np.ceil(end / period - 1e-9))
    converged = stopped = False
    flags, read_flags = ServoFlags(), _flag_reader(handles, context)
    plan_error = None
    wall = time.perf_counter()
    try:
        for k in range(1, steps + 1):
            simulator.AdvanceTo(min(k * period, end))
            stop = monitor.check(context.get_time())
            flags.record(context.get_time(), *read_flags())
            if stop:
                converged = not (monitor.fov_exit and sc.features.respect_image_bounds)
                stopped = True
                break
    except DrakeIbvsError as error:  # a planner failure ends the run with its status
        plan_error = str(error)
    wall = time.perf_counter() - wall

    plant_context = handles.plant.GetMyContextFromRoot(context)
    s_end = handles.features.GetOutputPort("features").Eval(
        handles.features.GetMyContextFromRoot(context)
    )
    q_end = handles.plant.GetPositions(plant_context, handles.robot.arm)
    logs = _logs(handles, context)
    start, goal = FramePositions(handles.plant, handles.robot).path(
        np.array([handles.initial_q, handles.goal_q]),
        handles.robot.led_frames[sc.planner.knot_index],
    )
    deviation = np.nan
    path = None
    if logs.servo_start is not None:
        path = logs.knot_positions[logs.times >= logs.servo_start - 1e-9]
        if len(path):
            deviation = 1000.0 * float(np.max(metrics.segment_distance(path, start, goal)))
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
    goal_sigma, final_sigma = run_facts.exact_singular_values(handles, handles.goal_q, q_end)
    threshold = sc.controller.singular_threshold
    result = classify(
        converged=converged,
        fov_exit=monitor.fov_exit,
        fov_exit_time=monitor.fov_exit_time,
        respect_image_bounds=sc.features.respect_image_bounds,
        sim_time=summary.sim_time_s,
        servo_start=logs.servo_start,
        flags=flags,
        plan_error=plan_error,
        joint_error_rad=summary.final_joint_error_rad,
        goal_singular_value=goal_sigma if goal_sigma < threshold else None,
        final_singular_value=final_sigma if final_sigma < threshold else None,
        joint_limit_note=run_facts.joint_limit_note(handles, flags.held_joints()),
    )
    summary.status, summary.reason = result.status, result.reason
    summary.details = run_facts.run_details(handles, context, monitor, stopped, converged)
    summary.details["goal_min_singular_value_px_per_rad"] = goal_sigma
    summary.details["final_min_singular_value_px_per_rad"] = final_sigma
    if meshcat is not None:
        if handles.visualizer is not None:
            handles.visualizer.StopRecording()
        draw_knot_paths(meshcat, path, start, goal)
        if handles.visualizer is not None:
            handles.visualizer.PublishRecording()
    if output is not None:
        write_outputs(output, summary, handles, meshcat)
    return summary


def _flag_reader(handles: DiagramHandles, context):
    """A function of no argument: the servo's (waiting, joint_limit, singular) flags, the
    measured RMS image error and the joints a limit holds now, for :class:`ServoFlags`."""
    servo_context = handles.servo.GetMyContextFromRoot(context)
    ports = [handles.servo.GetOutputPort(name) for name in ("waiting", "joint_limit", "singular")]
    limited = handles.servo.GetOutputPort("limited_joints")
    features = handles.features.GetOutputPort("features")
    features_context = handles.features.GetMyContextFromRoot(context)

    def read() -> tuple[float, float, float, float, np.ndarray]:
        s = features.Eval(features_context)
        error = metrics.image_error_rms(s, handles.goal_features)
        waiting, limit, singular = (port.Eval(servo_context)[0] for port in ports)
        return waiting, limit, singular, error, limited.Eval(servo_context)

    return read


def _output_folder(path: Path) -> Path:
    """``path`` as a folder the run can write into (made if needed), checked before the run."""
    if path.exists() and not path.is_dir():
        raise DrakeIbvsError(f"--output-dir {path} exists and is not a folder.")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".drake_ibvs_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise DrakeIbvsError(f"--output-dir {path} cannot be written: {error.strerror}.") from None
    return path
