"""``drake-ibvs simulate SCENARIO [options]``: its arguments and runner.

Prints the summary JSON (exactly the keys of :data:`drake_ibvs.diagram.simulate.SUMMARY_KEYS`)
to stdout and one human line to stderr; a user error (:class:`DrakeIbvsError`: unknown
scenario, bad YAML or option, planner failure) prints ``drake-ibvs simulate: error: ...`` to
stderr and returns 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_ibvs.control.modes import JACOBIANS, REFERENCES
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.faults import FaultConfig
from drake_ibvs.station.arms import ARMS
from drake_ibvs.station.config import FEATURE_SOURCES, RENDERERS

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``simulate`` sub-command's arguments to ``parser``."""
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="built-in scenario name (paper-case1, paper-case2, ur5e-case1, paper-occlusion), "
        "random-N (random "
        "task N of the --robot's family: its built-in case with another initial and goal pose, "
        "drake_ibvs.diagram.tasks) or a scenario YAML path",
    )
    parser.add_argument(
        "--scenario-text",
        default=None,
        metavar="YAML",
        help="scenario overrides as YAML, loaded over the scenario, e.g. "
        "'{controller: {gain: 2}, features: {noise_px: 1}}'; the flags below are shorthands "
        "for such overrides and are applied after it",
    )
    parser.add_argument(
        "--robot",
        choices=sorted(ARMS),
        default="puma560",
        help="the arm of random-N tasks (default: puma560)",
    )
    parser.add_argument(
        "--reference",
        choices=REFERENCES,
        default=None,
        help="planned: the paper's image trajectories; direct: s* = goal image (plain IBVS) "
        "(default: the scenario's)",
    )
    parser.add_argument(
        "--jacobian",
        choices=JACOBIANS,
        default=None,
        help="on-line estimate (broyden, rls) or a ground-truth baseline: J at the current q "
        "(true), at the goal, constant (true-desired: conventional IBVS), or their mean "
        "(true-mean) (default: the scenario's)",
    )
    parser.add_argument(
        "--features",
        choices=FEATURE_SOURCES,
        default=None,
        help="rendered: RgbdSensor images + blob extraction; projected: the paper's pinhole "
        "model with rounding and noise (default: the scenario's)",
    )
    parser.add_argument(
        "--renderer",
        choices=RENDERERS,
        default=None,
        help="render engine of rendered features: vtk (RenderEngineVtk, headless) or gl "
        "(RenderEngineGl, faster, needs an X display: xvfb-run -a) (default: the scenario's, "
        "vtk)",
    )
    parser.add_argument("--seed", type=int, default=None, help="noise seed (default: scenario's)")
    parser.add_argument(
        "--ignore-image-bounds",
        action="store_true",
        help="measure points outside the image (the paper's simulation convention; projected "
        "features only); fov_exit is still reported",
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=None,
        metavar="PX",
        help="uniform pixel noise bound a, U[-a, a] (projected; default: the scenario's, 3)",
    )
    parser.add_argument(
        "--gain",
        type=float,
        default=None,
        metavar="LAMBDA",
        help="IBVS gain lambda (1/s; lambda * camera period < 1), far from the goal when the "
        "gain is scheduled (default: the scenario's; the paper scenarios: 3.75)",
    )
    parser.add_argument(
        "--gain-at-goal",
        type=float,
        default=None,
        metavar="LAMBDA",
        help="IBVS gain at zero image error (1/s), rising to --gain over the scenario's "
        "controller.gain_error_scale_px; 0 for a constant gain (default: the scenario's; the "
        "paper scenarios: 2)",
    )
    parser.add_argument(
        "--max-joint-velocity",
        nargs="+",
        default=None,
        metavar="RAD_S",
        help="joint-velocity limits of the command (rad/s): six values, one for all joints, "
        "or 'none' (default: the scenario's; the paper scenarios: none; PUMA-like: 1 1 1 2 2 2)",
    )
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="simulated time limit (s)"
    )
    faults = parser.add_argument_group(
        "a dropout fault (shorthand for --scenario-text '{faults: [{kind: dropout, ...}]}')"
    )
    faults.add_argument(
        "--drop-features",
        type=int,
        default=None,
        metavar="N",
        help="hide N LEDs (drawn from the seed) for a while",
    )
    faults.add_argument(
        "--drop-start",
        type=float,
        default=None,
        metavar="S",
        help="when (s; default 40 %% of the way along the plan)",
    )
    faults.add_argument(
        "--drop-duration", type=float, default=1.0, metavar="S", help="how long (s; default 1)"
    )
    faults.add_argument(
        "--drop-camera",
        choices=("left", "right", "both"),
        default="both",
        help="which camera loses them (default both)",
    )
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="visualise live in Meshcat at real time (prints the URL; waits for Enter at the "
        "end when stdin is a terminal)",
    )
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="write summary.json, details.json, image-plane and error plots, replay.html",
    )
    parser.add_argument(
        "--json", type=Path, default=None, metavar="PATH", help="also write the summary JSON here"
    )


def run(args: argparse.Namespace) -> int:
    """Run the sub-command; returns the exit status (0, or 2 for a user error)."""
    try:
        return _run(args)
    except DrakeIbvsError as error:
        print(f"drake-ibvs simulate: error: {error}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from drake_ibvs.diagram.simulate import simulate
    from drake_ibvs.diagram.tasks import load_task

    scenario = load_task(args.scenario, robot=args.robot)
    scenario = scenario.with_overrides(args.scenario_text).with_overrides(shorthand_overrides(args))
    if args.drop_features is not None:  # added to the scenario's own faults
        scenario = scenario.replace(faults=[*scenario.faults, _dropout(args)]).validate()
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr, flush=True)
    summary = simulate(
        scenario,
        duration=args.duration,
        output_dir=args.output_dir,
        meshcat=meshcat,
        realtime_rate=1.0 if meshcat is not None else 0.0,  # watchable live
    )
    text = summary.to_json()
    print(text)
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(text + "\n")
        except OSError as error:
            raise DrakeIbvsError(f"cannot write --json {args.json}: {error}") from error
    d = summary.details
    status = f"{summary.status}: {summary.reason}"
    if summary.fov_exit and summary.status != "fov_exit":
        status += " (a feature left the image)"
    if d.get("reexplorations"):
        status += f", after {d['reexplorations']} re-exploration(s)"
        if d.get("stall_reexplorations"):
            status += f" ({d['stall_reexplorations']} after a stall short of the goal)"
    print(
        f"{d.get('scenario')} [{d.get('reference')}, {d.get('jacobian')} J, "
        f"{d.get('features')}]: {status} "
        f"({summary.wall_time_s:.1f} s wall); image error {summary.final_image_error_px:.2f} px, "
        f"joint error {summary.final_joint_error_rad:.3f} rad, knot path deviation "
        f"{summary.max_path_deviation_mm:.1f} mm",
        file=sys.stderr,
    )
    if args.output_dir is not None:
        print(f"results in {args.output_dir}", file=sys.stderr)
    if meshcat is not None and sys.stdin.isatty():
        input(f"Meshcat replay at {meshcat.web_url()}; press Enter to exit. ")
    return 0


def shorthand_overrides(args: argparse.Namespace) -> dict:
    """The scenario overrides (``Scenario.with_overrides``) that the shorthand flags stand for."""
    overrides: dict = {}

    def put(section: str | None, key: str, value: object) -> None:
        if value is not None:
            (overrides.setdefault(section, {}) if section else overrides)[key] = value

    put("planner", "reference", args.reference)
    put(None, "jacobian", args.jacobian)
    put("features", "source", args.features)
    put("features", "renderer", args.renderer)
    put("features", "seed", args.seed)
    put("features", "noise_px", args.noise)
    if args.ignore_image_bounds:
        put("features", "respect_image_bounds", False)
    put("controller", "gain", args.gain)
    controller = overrides.setdefault("controller", {})
    if args.gain_at_goal is not None:  # 0: a constant gain
        controller["gain_at_goal"] = args.gain_at_goal or None
    if args.max_joint_velocity is not None:
        controller["max_joint_velocity"] = _joint_velocity_limits(args.max_joint_velocity)
    return overrides


def _dropout(args: argparse.Namespace) -> FaultConfig:
    """The fault of ``--drop-features N`` and its options."""
    return FaultConfig(
        kind="dropout",
        count=args.drop_features,
        start=args.drop_start,
        duration=args.drop_duration,
        cameras=args.drop_camera,
    )


def _joint_velocity_limits(values: list[str]) -> list[float] | None:
    """``--max-joint-velocity``: six numbers, one for all joints, or 'none'."""
    if [v.lower() for v in values] == ["none"]:
        return None
    try:
        return [float(v) for v in values]
    except ValueError:
        raise DrakeIbvsError(
            f"--max-joint-velocity takes six numbers (rad/s), one, or 'none'; got "
            f"{' '.join(values)}."
        ) from None
