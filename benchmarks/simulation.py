"""Closed-loop acceptance and speed of the Drake diagram.

Usage::

    python benchmarks/simulation.py                  # acceptance matrix + timing -> JSON + table
    python benchmarks/simulation.py --features projected --skip-timing
    python benchmarks/simulation.py --seeds 0 1 2 3 4 --jobs 2 --output /tmp/sim.json
    xvfb-run -a python benchmarks/simulation.py --renderers vtk gl   # RenderEngineGl too

(a) Acceptance matrix: paper-case1 and paper-case2 x {planned + broyden, planned + the
scenario's Jacobian (rls), direct + each ground-truth J (true, true-desired, true-mean)} x
features {projected, rendered with each of --renderers}, each run to convergence,
field-of-view exit or the scenario's duration with ``simulate``; the summary keys, the stop
reason and, for planned runs, the planner's latency and the error of its views against the
ground truth (docs/design.md §2, from the model: analysis only).
(b) Speed: paper-case1, projected and rendered features: the real-time factor end to end (the
scenario's planned run again, alone, planning included, best of the repeats) and in steady
state (simulated time per wall-clock second over windows after the plan, and per CPU second of
the process), against the bare plant (the same MultibodyPlant + SceneGraph + work cell, same
time step, alone, with constant gravity-holding actuation) over the same simulated time (CPU);
for information also the plant + joint servo holding still. Every steady-state timing is the
minimum over repeats because the machine may be shared. A real-time factor is simulated over
wall-clock time, so the targets use wall time; the CPU figure (``time.process_time``) adds the
software renderer's worker threads and is recorded and reported beside it.

See benchmarks/README.md ("simulation.py") for the targets. Failing planned runs save the
planner's exact inputs (``drake-ibvs plan`` JSON) under ``/tmp/planner_failures/``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from drake_ibvs.control.ibvs_law import PUMA560_MAX_JOINT_VELOCITY  # noqa: E402
from drake_ibvs.control.modes import TRUE_JACOBIANS  # noqa: E402
from drake_ibvs.station.config import RENDERERS  # noqa: E402

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "simulation.json"
FAILURES = Path("/tmp/planner_failures")
CASES = ("paper-case1", "paper-case2")
FEATURES = ("projected", "rendered")
JOINT_ERROR_TARGET = 0.02
TARGET_RTF = {"projected": 50.0, "rendered": 5.0}
TARGET_RATIO = 2.0
# The direct baseline with each ground-truth J: at the current q, at the goal, their mean.
DIRECT_JACOBIANS = tuple(TRUE_JACOBIANS)
#: Controller overrides of the matrix's servo variants. The paper gives neither its gain nor
#: joint-velocity limits. The scenarios' servo (3.75 1/s falling to 2 1/s at the goal, no
#: limits) reproduces Figs. 7a and 8a; "constant-gain" is it without the fall (3.75 1/s
#: throughout); with PUMA-like limits (2 1/s, 1 1 1 2 2 2 rad/s) plain stereo IBVS stays in
#: view.
SERVOS: dict[str, dict[str, Any]] = {
    "scenario": {},
    "constant-gain": {"gain_at_goal": None},
    "puma-limits": {
        "gain": 2.0,
        "gain_at_goal": None,
        "max_joint_velocity": [float(v) for v in PUMA560_MAX_JOINT_VELOCITY],
    },
}
#: The acceptance rows: planned + broyden and direct + true (J at the current q). The
#: other rows (planned + the scenario's rls, direct with the goal's J or the mean J) are
#: measured and reported, not targets.
TARGET_JACOBIANS = {"planned": ("broyden",), "direct": ("true",)}


# --------------------------------------------------------------------------- helpers


def _modes(features: list[str], renderers: list[str]) -> list[tuple[str, str | None]]:
    """(features, renderer) pairs: projected features have no renderer."""
    out: list[tuple[str, str | None]] = []
    for f in features:
        out.extend([(f, None)] if f == "projected" else [(f, r) for r in renderers])
    return out


def _label(features: str, renderer: str | None, servo: str = "scenario") -> str:
    label = features if renderer is None else f"{features}/{renderer}"
    return label if servo == "scenario" else f"{label}, {servo} servo"


def _with_servo(scenario, servo: str):
    """``scenario`` with the controller overrides of ``SERVOS[servo]``."""
    return scenario.with_overrides({"controller": SERVOS[servo]})


def _configs(scenario_jacobian: str, servo: str = "scenario") -> list[tuple[str, str]]:
    """(reference, jacobian) pairs of the matrix (other servos: not the scenario's J)."""
    out = [("planned", "broyden")]
    own = scenario_jacobian != "broyden" and scenario_jacobian not in TRUE_JACOBIANS
    if own and servo == "scenario":
        out.append(("planned", scenario_jacobian))
    out.extend(("direct", jacobian) for jacobian in DIRECT_JACOBIANS)
    return out


def _overrides(
    features: str, renderer: str | None, reference: str | None = None,
    jacobian: str | None = None, seed: int | None = None,
) -> dict[str, Any]:
    """The scenario overrides of one matrix cell."""
    source = {"source": features, "renderer": renderer, "seed": seed}
    out: dict[str, Any] = {"features": {k: v for k, v in source.items() if v is not None}}
    if reference is not None:
        out["planner"] = {"reference": reference}
    if jacobian is not None:
        out["jacobian"] = jacobian
    return out


def _stereo_json(a: np.ndarray) -> dict:
    return {"left": np.asarray(a[0]).tolist(), "right": np.asarray(a[1]).tolist()}


def planner_replay(
    scenario, features: str, renderer: str | None, jacobian: str, seed: int
) -> dict[str, Any]:
    """Re-run the loop to just before the plan; return the planner's exact inputs and the
    ground-truth views (analysis only), plus the planning latency on those inputs."""
    from pydrake.systems.analysis import Simulator
    from scipy.spatial.transform import Rotation

    from drake_ibvs.diagram.builder import build_diagram
    from drake_ibvs.station.robot import FramePositions

    diagram, h = build_diagram(
        scenario.with_overrides(_overrides(features, renderer, "planned", jacobian, seed))
    )
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(h.planner.plan_time - 0.5 * h.scenario.camera_period)
    memory = h.planner.get_memory(h.planner.GetMyContextFromRoot(simulator.get_context()))
    m = h.num_points
    cfg = h.scenario.planner
    inputs = {
        "initial": _stereo_json(memory.initial.reshape(2, m, 2)),
        "goal": _stereo_json(h.goal_features.reshape(2, m, 2)),
        "extra_poses": [_stereo_json(v) for v in memory.exploration_views],
        "views": cfg.views,
        "knot_index": cfg.knot_index,
    }
    if cfg.method:
        inputs["method"] = cfg.method
    out: dict[str, Any] = {"inputs": inputs}
    t = time.perf_counter()
    try:
        plan = h.planner.plan(memory.initial, memory.exploration_views)
    except Exception as error:  # noqa: BLE001 - recorded for the report
        out["error"] = f"{type(error).__name__}: {error}"
        return out
    out["latency_s"] = time.perf_counter() - t

    # Ground truth (docs/design.md §2): the knot LED on the straight line, rotation about w.
    kinematics, robot = FramePositions(h.plant, h.robot), h.robot

    def pose_and_leds(q):
        X = kinematics.poses(q, [robot.flange_frame])[0]
        return X.rotation().matrix(), kinematics.positions(q, robot.led_frames)

    R0, P0 = pose_and_leds(h.initial_q)
    R1, P1 = pose_and_leds(h.goal_q)
    rotvec = Rotation.from_matrix(R1 @ R0.T).as_rotvec()
    G0, Gn = P0[cfg.knot_index], P1[cfg.knot_index]
    fractions = np.linspace(0.0, 1.0, cfg.views + 1)
    truth = []
    for f in fractions:
        X = (P0 - G0) @ Rotation.from_rotvec(f * rotvec).as_matrix().T + G0 + f * (Gn - G0)
        truth.append(np.stack([cam.project(X)[0] for cam in h.cameras]))
    err = np.linalg.norm(plan.views - np.asarray(truth), axis=-1)[1:-1]
    out.update(
        view_error_mean_px=float(err.mean()),
        view_error_max_px=float(err.max()),
        rotation_angle_deg=float(np.degrees(plan.rotation_angle)),
        true_rotation_angle_deg=float(np.degrees(np.linalg.norm(rotvec))),
        method=plan.method,
    )
    return out


def run_case(args: tuple[str, str, str | None, str, str, str, int]) -> dict[str, Any]:
    """One acceptance run (picklable for multiprocessing)."""
    from drake_ibvs.diagram.scenario import load_scenario
    from drake_ibvs.diagram.simulate import simulate

    name, features, renderer, servo, reference, jacobian, seed = args
    scenario = _with_servo(load_scenario(name), servo)
    row: dict[str, Any] = {
        "scenario": name,
        "features": features,
        "renderer": renderer,
        "servo": servo,
        "reference": reference,
        "jacobian": jacobian,
        "seed": seed,
    }
    try:
        summary = simulate(
            scenario, overrides=_overrides(features, renderer, reference, jacobian, seed)
        )
        row["summary"] = summary.to_dict()
        row["details"] = summary.details
    except Exception as error:  # noqa: BLE001 - a failed run is a result
        row["error"] = f"{type(error).__name__}: {error}"
    if reference == "planned":
        replay = planner_replay(scenario, features, renderer, jacobian, seed)
        row["planner"] = {k: v for k, v in replay.items() if k != "inputs"}
        failed = "error" in row or not row["summary"]["converged"]
        bad_plan = replay.get("view_error_mean_px", np.inf) > 10.0
        if failed or bad_plan or "error" in replay:
            FAILURES.mkdir(parents=True, exist_ok=True)
            mode = re.sub(r"[/, ]+", "_", _label(features, renderer, servo))
            path = FAILURES / f"{name}_{mode}_{jacobian}_seed{seed}.json"
            path.write_text(json.dumps(replay["inputs"], indent=1) + "\n")
            row["planner"]["inputs_saved_to"] = str(path)
    return row


def _group(row: dict) -> tuple[str, str | None, str]:
    """(features, renderer, servo) of a matrix row."""
    return row["features"], row.get("renderer"), row.get("servo", "scenario")


def _targets(rows: list[dict]) -> list[dict]:
    """PASS/FAIL of the acceptance targets over the matrix rows (all runs must pass)."""
    out = []

    def add(label: str, runs: list[dict], check) -> None:
        if not runs:
            return
        ok = [bool(check(r["summary"])) for r in runs]
        reference, jacobian, servo = (runs[0][k] for k in ("reference", "jacobian", "servo"))
        out.append(
            {
                "target": label,
                "pass": all(ok),
                "runs": len(ok),
                "passed_runs": sum(ok),
                "issue_target": servo == "scenario" and jacobian in TARGET_JACOBIANS[reference],
            }
        )

    def pick(sel: list[dict], scenario: str, reference: str, jac: str | None = None) -> list:
        return [
            r
            for r in sel
            if r["scenario"] == scenario
            and r["reference"] == reference
            and (jac is None or r["jacobian"] == jac)
        ]

    for group in sorted({_group(r) for r in rows}, key=str):
        sel = [r for r in rows if _group(r) == group and "summary" in r]
        mode = _label(*group)
        for jac in sorted({r["jacobian"] for r in sel if r["reference"] == "planned"}):
            add(
                f"{mode}: paper-case1 planned+{jac}: converged, no fov_exit, "
                f"joint error <= {JOINT_ERROR_TARGET} rad",
                pick(sel, "paper-case1", "planned", jac),
                lambda s: (
                    s["converged"]
                    and not s["fov_exit"]
                    and s["final_joint_error_rad"] <= JOINT_ERROR_TARGET
                ),
            )
            add(
                f"{mode}: paper-case2 planned+{jac}: converged",
                pick(sel, "paper-case2", "planned", jac),
                lambda s: s["converged"],
            )
        for jac in DIRECT_JACOBIANS:
            add(
                f"{mode}: paper-case1 direct+{jac}: fov_exit",
                pick(sel, "paper-case1", "direct", jac),
                lambda s: s["fov_exit"],
            )
            add(
                f"{mode}: paper-case2 direct+{jac}: not converged",
                pick(sel, "paper-case2", "direct", jac),
                lambda s: not s["converged"],
            )
    errors = [r for r in rows if "summary" not in r]
    if errors:
        out.append(
            {
                "target": "every run completes",
                "pass": False,
                "runs": len(rows),
                "passed_runs": len(rows) - len(errors),
                "issue_target": True,
            }
        )
    return out


# --------------------------------------------------------------------------- timing


def _window_cost(simulator, window: float, reps: int) -> dict[str, float]:
    """min over reps of (process CPU s, wall s) per simulated second, advancing by window."""
    cpu, wall = [], []
    for _ in range(reps):
        t0 = simulator.get_context().get_time()
        c, w = time.process_time(), time.perf_counter()
        simulator.AdvanceTo(t0 + window)
        cpu.append((time.process_time() - c) / window)
        wall.append((time.perf_counter() - w) / window)
    return {
        "cpu_s_per_sim_s": min(cpu),
        "wall_s_per_sim_s": min(wall),
        "cpu_s_per_sim_s_median": float(np.median(cpu)),
    }


def _bare_plant(scenario, hold_servo: bool):
    """The plant alone (constant gravity-holding actuation) or with the joint servo at rest."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_ibvs.station.joint_servo import add_joint_servo
    from drake_ibvs.station.robot import add_robot

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, scenario.plant.time_step)
    robot = add_robot(plant)
    plant.Finalize()
    q0 = np.asarray(scenario.initial_q, dtype=float)
    plant.SetDefaultPositions(robot.arm, q0)
    if hold_servo:
        servo = add_joint_servo(builder, plant, robot, scenario.plant, q0)
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
        builder.Connect(zero.get_output_port(), servo.position_command)
        builder.Connect(zero.get_output_port(), servo.velocity_command)
    else:
        context = plant.CreateDefaultContext()
        tau = -plant.CalcGravityGeneralizedForces(context)
        source = builder.AddSystem(ConstantVectorSource(tau))
        builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    return simulator


class _Breakdown:
    """Exclusive process-CPU time of the Python systems' callbacks (patched class methods)."""

    def __init__(self) -> None:
        from drake_ibvs.systems.broyden_jacobian_estimator import BroydenJacobianEstimator
        from drake_ibvs.systems.ibvs_controller import IbvsController
        from drake_ibvs.systems.image_trajectory_planner import ImageTrajectoryPlanner
        from drake_ibvs.systems.projected_stereo_features import ProjectedStereoFeatures
        from drake_ibvs.systems.stereo_feature_extractor import StereoFeatureExtractor
        from drake_ibvs.systems.true_image_jacobian import TrueImageJacobian

        self.targets = [
            (ProjectedStereoFeatures, "_sample"),
            (StereoFeatureExtractor, "_sample"),  # exclusive: rendering the two images
            (StereoFeatureExtractor, "extract"),  # the blob extraction
            (BroydenJacobianEstimator, "_update"),
            (TrueImageJacobian, "_calc_jacobian"),
            (IbvsController, "_update"),
            (ImageTrajectoryPlanner, "_update"),
            (ImageTrajectoryPlanner, "_calc_reference"),
            (ImageTrajectoryPlanner, "_calc_reference_rate"),
        ]
        self.totals: dict[str, float] = {}
        self._stack: list[float] = []
        self._saved: list[tuple[type, str, Any]] = []

    def __enter__(self) -> _Breakdown:
        for cls, name in self.targets:
            original = cls.__dict__[name]
            self._saved.append((cls, name, original))
            setattr(cls, name, self._wrap(f"{cls.__name__}.{name}", original))
        return self

    def __exit__(self, *exc: object) -> None:
        for cls, name, original in self._saved:
            setattr(cls, name, original)

    def _wrap(self, key: str, fn):
        def wrapped(*args, **kwargs):
            self._stack.append(0.0)
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.process_time() - start
                nested = self._stack.pop()
                self.totals[key] = self.totals.get(key, 0.0) + elapsed - nested
                if self._stack:
                    self._stack[-1] += elapsed

        return wrapped


def timing(
    name: str, features: str, renderer: str | None, window: float, reps: int
) -> dict[str, Any]:
    """Steady-state cost of the diagram after the plan vs the bare plant (module docstring)."""
    from pydrake.systems.analysis import Simulator

    from drake_ibvs.diagram.builder import build_diagram
    from drake_ibvs.diagram.scenario import load_scenario

    scenario = load_scenario(name)
    diagram, h = build_diagram(scenario.with_overrides(_overrides(features, renderer)))
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(h.planner.plan_time + 2 * scenario.camera_period)  # planned
    bare = _bare_plant(scenario, hold_servo=False)
    held = _bare_plant(scenario, hold_servo=True)
    bare_window = max(window, 2.0)
    before = _window_cost(bare, bare_window, reps)
    diag = _window_cost(simulator, window, reps)
    after = _window_cost(bare, bare_window, reps)
    servo = _window_cost(held, bare_window, reps)
    bare_cpu = min(before["cpu_s_per_sim_s"], after["cpu_s_per_sim_s"])
    bare_wall = min(before["wall_s_per_sim_s"], after["wall_s_per_sim_s"])
    # Where the time goes: the Python callbacks (exclusive), on a second, instrumented run.
    with _Breakdown() as breakdown:
        d2, h2 = build_diagram(scenario.with_overrides(_overrides(features, renderer)))
        sim2 = Simulator(d2)
        sim2.Initialize()
        sim2.AdvanceTo(h2.planner.plan_time + 2 * scenario.camera_period)
        breakdown.totals.clear()
        t0 = sim2.get_context().get_time()
        cpu = time.process_time()
        sim2.AdvanceTo(t0 + window)
        cpu = (time.process_time() - cpu) / window
    python_ms = {k: 1000 * v / window for k, v in sorted(breakdown.totals.items())}
    return {
        "scenario": name,
        "features": features,
        "renderer": renderer,
        "python_callbacks_ms_per_sim_s": python_ms,
        "python_callbacks_total_ms_per_sim_s": sum(python_ms.values()),
        "instrumented_total_ms_per_sim_s": 1000 * cpu,
        "window_sim_s": window,
        "repeats": reps,
        "diagram": diag,
        "bare_plant": {"cpu_s_per_sim_s": bare_cpu, "wall_s_per_sim_s": bare_wall},
        "plant_with_servo_holding": servo,
        "steady_rtf_cpu": 1.0 / diag["cpu_s_per_sim_s"],
        "steady_rtf_wall": 1.0 / diag["wall_s_per_sim_s"],
        "ratio_to_bare_cpu": diag["cpu_s_per_sim_s"] / bare_cpu,
        "ratio_to_bare_wall": diag["wall_s_per_sim_s"] / bare_wall,
        "ratio_to_plant_with_servo_cpu": diag["cpu_s_per_sim_s"] / servo["cpu_s_per_sim_s"],
    }


def end_to_end(
    name: str, features: str, renderer: str | None, seed: int, repeats: int = 3
) -> dict[str, Any]:
    """The real-time factor of the scenario's own planned run (exploration, planning, servo
    and the per-period monitor; build excluded), run alone after the matrix so that no
    parallel run shares the cores; the best of ``repeats`` identical runs (timeit's rule: the
    fastest run is the one least disturbed by the rest of the machine)."""
    from drake_ibvs.diagram.scenario import load_scenario
    from drake_ibvs.diagram.simulate import simulate

    scenario = load_scenario(name)
    runs = [
        simulate(scenario, overrides=_overrides(features, renderer, seed=seed))
        for _ in range(max(1, repeats))
    ]
    rtfs = [run.sim_time_s / run.wall_time_s for run in runs]
    return {
        "end_to_end_rtf": max(rtfs),
        "end_to_end_rtf_median": float(np.median(rtfs)),
        "end_to_end_repeats": len(runs),
        "end_to_end_run": f"planned+{scenario.jacobian}",
        "end_to_end_converged": all(run.converged for run in runs),
    }


# --------------------------------------------------------------------------- report


def _fmt(v: Any, spec: str = ".3f") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def print_table(result: dict) -> None:
    header = (
        f"{'scenario':12} {'features, servo':26} {'reference':9} {'J':12} {'seed':>4} {'conv':>4} "
        f"{'fov':>4} {'img px':>7} {'q rad':>7} {'dev mm':>7} {'sim s':>6} {'wall s':>7} "
        f"{'stop':9} {'plan px':>8} {'plan s':>7}"
    )
    print(header)
    print("-" * len(header))
    for r in result["runs"]:
        s = r.get("summary")
        p = r.get("planner", {})
        if s is None:
            print(
                f"{r['scenario']:12} {_label(*_group(r)):26} "
                f"{r['reference']:9} {r['jacobian']:12} {r['seed']:>4} ERROR {r['error'][:90]}"
            )
            continue
        print(
            f"{r['scenario']:12} {_label(*_group(r)):26} "
            f"{r['reference']:9} {r['jacobian']:12} {r['seed']:>4} "
            f"{_fmt(s['converged']):>4} {_fmt(s['fov_exit']):>4} "
            f"{_fmt(s['final_image_error_px'], '.2f'):>7} "
            f"{_fmt(s['final_joint_error_rad'], '.3f'):>7} "
            f"{_fmt(s['max_path_deviation_mm'], '.1f'):>7} {_fmt(s['sim_time_s'], '.1f'):>6} "
            f"{_fmt(s['wall_time_s'], '.2f'):>7} {r['details']['stop_reason']:9} "
            f"{_fmt(p.get('view_error_mean_px'), '.2f'):>8} "
            f"{_fmt(p.get('latency_s'), '.2f'):>7}"
        )
    if result.get("timing"):
        print()
        print(
            f"{'features':12} {'end-to-end RTF':>14} {'steady RTF':>10} {'(CPU)':>6} "
            f"{'CPU ms/s':>9} {'bare ms/s':>9} {'servo ms/s':>10} {'ratio bare':>10} "
            f"{'ratio servo':>11}"
        )
        for t in result["timing"]:
            print(
                f"{_label(t['features'], t.get('renderer')):12} "
                f"{_fmt(t.get('end_to_end_rtf'), '.1f'):>14} "
                f"{t['steady_rtf_wall']:>10.1f} {t['steady_rtf_cpu']:>6.1f} "
                f"{1000 * t['diagram']['cpu_s_per_sim_s']:>9.1f} "
                f"{1000 * t['bare_plant']['cpu_s_per_sim_s']:>9.1f} "
                f"{1000 * t['plant_with_servo_holding']['cpu_s_per_sim_s']:>10.1f} "
                f"{t['ratio_to_bare_cpu']:>10.2f} {t['ratio_to_plant_with_servo_cpu']:>11.2f}"
            )
    print()
    for t in result["timing"] or []:
        parts = ", ".join(
            f"{k.replace('ImageTrajectoryPlanner', 'Planner')} {v:.2f}"
            for k, v in t["python_callbacks_ms_per_sim_s"].items()
            if v > 0
        )
        print(
            f"{_label(t['features'], t.get('renderer'))}: Python callbacks "
            f"{t['python_callbacks_total_ms_per_sim_s']:.1f} "
            f"of {t['instrumented_total_ms_per_sim_s']:.1f} ms CPU per sim s ({parts})"
        )
    for heading, issue in (("Issue targets", True), ("Also measured", False)):
        print(f"\n{heading}:")
        for t in result["targets"]:
            if t.get("issue_target", False) != issue:
                continue
            extra = ""
            if t.get("runs", 0) > 1:
                extra = f"  [{t['passed_runs']}/{t['runs']} runs]"
            elif "value" in t:
                extra = f"  [{t['value']:.2f}]"
            if issue:
                print(f"{'PASS' if t['pass'] else 'FAIL'}  {t['target']}{extra}")
            else:  # an observation, not a target: say whether it held in every run
                print(f"{'yes' if t['pass'] else 'no':4}  {t['target']}{extra}")


def _drake_version(pydrake) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("drake")
    except PackageNotFoundError:
        return getattr(pydrake, "__version__", "unknown")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=list(CASES))
    parser.add_argument("--features", nargs="+", default=list(FEATURES), choices=FEATURES)
    parser.add_argument(
        "--renderers",
        nargs="+",
        default=["vtk"],
        choices=RENDERERS,
        help="render engines of the rendered runs (gl needs an X display: xvfb-run -a)",
    )
    parser.add_argument(
        "--servos",
        nargs="+",
        default=list(SERVOS),
        choices=list(SERVOS),
        help="controller variants: the scenario's (gain 3.75 falling to 2 at the goal, no "
        "limits), constant-gain (3.75 throughout) and puma-limits (gain 2, joint-velocity "
        "limits 1 1 1 2 2 2 rad/s)",
    )
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--jobs", type=int, default=1, help="parallel acceptance runs")
    parser.add_argument("--skip-timing", action="store_true")
    parser.add_argument("--window", type=float, default=5.0, help="timing window (sim s)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)

    import pydrake

    from drake_ibvs.diagram.scenario import load_scenario

    started = time.perf_counter()
    jobs = []
    for name in args.scenarios:
        scenario_jacobian = load_scenario(name).jacobian
        for features, renderer in _modes(args.features, args.renderers):
            for servo in args.servos:
                for reference, jacobian in _configs(scenario_jacobian, servo):
                    # Rendered features carry no random noise: one seed is enough.
                    seeds = args.seeds if features == "projected" else args.seeds[:1]
                    for seed in seeds:
                        jobs.append((name, features, renderer, servo, reference, jacobian, seed))
    print(f"{len(jobs)} acceptance runs ...", file=sys.stderr, flush=True)
    if args.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            rows = pool.map(run_case, jobs, chunksize=1)
    else:
        rows = []
        for job in jobs:
            rows.append(run_case(job))
            print(
                f"  {job}: {rows[-1].get('summary', rows[-1].get('error'))}",
                file=sys.stderr,
                flush=True,
            )

    timings = []
    if not args.skip_timing:
        for features, renderer in _modes(args.features, args.renderers):
            print(f"timing {_label(features, renderer)} ...", file=sys.stderr, flush=True)
            window = args.window if features == "projected" else min(args.window, 2.0)
            reps = args.repeats if features == "projected" else min(args.repeats, 2)
            t = timing("paper-case1", features, renderer, window, reps)
            t.update(end_to_end("paper-case1", features, renderer, args.seeds[0], reps))
            timings.append(t)

    targets = _targets(rows)
    for t in timings:
        f, label = t["features"], _label(t["features"], t["renderer"])
        if "end_to_end_rtf" in t:
            targets.append(
                {
                    "target": f"{label}: paper-case1 end-to-end real-time factor "
                    f">= {TARGET_RTF[f]:g}",
                    "pass": t["end_to_end_rtf"] >= TARGET_RTF[f],
                    "value": t["end_to_end_rtf"],
                    "issue_target": True,
                }
            )
        targets.append(
            {
                "target": f"{label}: paper-case1 steady-state real-time factor "
                f">= {TARGET_RTF[f]:g} (CPU: {t['steady_rtf_cpu']:.2f})",
                "pass": t["steady_rtf_wall"] >= TARGET_RTF[f],
                "value": t["steady_rtf_wall"],
                "issue_target": True,
            }
        )
        if f == "projected":
            targets.append(
                {
                    "target": f"{f}: diagram cost <= {TARGET_RATIO:g} x bare plant",
                    "pass": t["ratio_to_bare_cpu"] <= TARGET_RATIO,
                    "value": t["ratio_to_bare_cpu"],
                    "issue_target": True,
                }
            )

    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    result = {
        "config": vars(args) | {"output": str(args.output)},
        "environment": {
            "python": platform.python_version(),
            "drake": _drake_version(pydrake),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "load_average_at_end": load,
        },
        "wall_time_s": time.perf_counter() - started,
        "runs": rows,
        "timing": timings,
        "targets": targets,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print_table(result)
    print(f"\nwrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
