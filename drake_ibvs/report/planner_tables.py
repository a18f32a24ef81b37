"""The paper's Tables I and II, measured on the inputs the planner of a simulated run has.

The inputs are those of the run itself: the scenario's diagram is simulated up to the plan
time, and the planner's record (the initial image and the exploration views, under the
scenario's noise) is planned again with each estimator.

* Table I: the eigenvalues of H (scaled to det H = 1) from each estimator, and their distance
  from the ideal {1, 1, e^(+-i theta)} (:func:`~drake_ibvs.analysis.metrics.
  eigenvalue_deviation`), theta the true turn of the gripper.
* Table II: the synthesised intermediate views against the images at the true intermediate
  poses of the straight path (:mod:`~drake_ibvs.report.ground_truth`), per view the mean
  distance of the points (px, both images) and that as a share of the gripper's width in the
  image (the largest distance between two of its points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_ibvs.analysis.metrics import eigenvalue_deviation, pose_error
from drake_ibvs.diagram.builder import build_diagram
from drake_ibvs.diagram.scenario import Scenario
from drake_ibvs.errors import DrakeIbvsError
from drake_ibvs.geometry.planner import DEFAULT_METHOD, PlanResult
from drake_ibvs.report import ground_truth
from drake_ibvs.station.arms import arm_named
from drake_ibvs.systems.image_trajectory_planner import ImageTrajectoryPlanner

__all__ = ["PlannerInputs", "eigenvalue_table", "planner_inputs", "view_table"]

#: The estimators of Table I: the paper's three (linear, eq. 13, eq. 17) and the default.
TABLE_I_METHODS = ("linear", "reprojection", "full", "bundle")


@dataclass
class PlannerInputs:
    """What the planner of a run plans from, and the system that plans it.

    Attributes:
        scenario: the run's scenario.
        planner: its :class:`~drake_ibvs.systems.image_trajectory_planner.
            ImageTrajectoryPlanner` (``plan`` re-plans with another estimator).
        initial: (4M,) the initial image.
        exploration_views: (K, 2, M, 2) the views recorded during the exploration.
        cameras: the true cameras (ground truth, for Table II only).
    """

    scenario: Scenario
    planner: ImageTrajectoryPlanner
    initial: np.ndarray
    exploration_views: np.ndarray
    cameras: tuple

    def plan(self, method: str | None = None) -> PlanResult:
        """The plan of this run's inputs with ``method`` (None: the scenario's)."""
        return self.planner.plan(self.initial, self.exploration_views, method=method)

    @property
    def true_rotation_deg(self) -> float:
        """The gripper's true turn from the initial to the goal pose (deg, from the model)."""
        arm = arm_named(self.scenario.robot)
        T0, T1 = (
            arm.forward_kinematics(q) for q in (self.scenario.initial_q, self.scenario.goal_q)
        )
        return float(np.degrees(pose_error(T0, T1)[1]))


def planner_inputs(scenario: Scenario) -> PlannerInputs:
    """Simulate ``scenario`` (planned reference) up to just before its plan time and read what
    the planner has recorded.

    Raises:
        DrakeIbvsError: the scenario does not plan, or the start is not fully in view.
    """
    if scenario.planner.reference != "planned":
        raise DrakeIbvsError(f"{scenario.name}: Tables I and II need the planned reference.")
    diagram, handles = build_diagram(scenario)
    simulator = Simulator(diagram)
    simulator.Initialize()
    planner = handles.planner
    simulator.AdvanceTo(planner.plan_time - 0.5 * scenario.camera_period)
    planner_context = planner.GetMyContextFromRoot(simulator.get_context())
    initial = planner.get_initial_features(planner_context)
    if initial is None:
        raise DrakeIbvsError(f"{scenario.name}: no complete initial image to plan from.")
    return PlannerInputs(
        scenario=handles.scenario,
        planner=planner,
        initial=initial,
        exploration_views=planner.get_exploration_views(planner_context),
        cameras=tuple(handles.cameras),
    )


def _normalised_eigenvalues(H: np.ndarray) -> np.ndarray:
    """(4,) eigenvalues of H / |det H|^(1/4), sign so that tr >= 0: the real ones first
    (largest first), then the complex ones (positive imaginary part first)."""
    Hn = H / abs(np.linalg.det(H)) ** 0.25
    Hn = -Hn if np.trace(Hn) < 0 else Hn
    values = np.linalg.eigvals(Hn)
    real = np.abs(values.imag) < 1e-6
    values = np.where(real, values.real, values)
    return values[np.lexsort((-values.imag, -values.real, ~real))]


def eigenvalue_table(inputs: PlannerInputs) -> dict:
    """Table I: per estimator, H's eigenvalues, their distance from {1, 1, e^(+-i theta)}, the
    planned turn and the plan's warnings (``theta`` = the true turn, deg)."""
    theta = inputs.true_rotation_deg
    rows = []
    for method in TABLE_I_METHODS:
        plan = inputs.plan(method)
        deviation, det_negative = eigenvalue_deviation(plan.H, np.radians(theta))
        values = _normalised_eigenvalues(plan.H)
        rows.append(
            {
                "method": method,
                "eigenvalues": [[float(v.real), float(v.imag)] for v in values],
                "deviation": deviation,
                "det_negative": bool(det_negative),
                "rotation_deg": float(np.degrees(plan.rotation_angle)),
                "reprojection_rms_px": float(plan.reprojection_rms_px),
                "warnings": list(plan.warnings),
            }
        )
    return {
        "task": inputs.scenario.name,
        "true_rotation_deg": theta,
        "noise_px": inputs.scenario.features.noise_px,
        "exploration_views": len(inputs.exploration_views),
        "rows": rows,
    }


def _gripper_width(views: np.ndarray) -> np.ndarray:
    """(K, 2) the largest distance between two points of each view and image (px)."""
    gaps = views[:, :, :, None, :] - views[:, :, None, :, :]  # (K, 2, M, M, 2)
    return np.linalg.norm(gaps, axis=-1).max(axis=(-1, -2))


def view_table(inputs: PlannerInputs, methods: tuple[str, ...] | None = None) -> dict:
    """Table II: per estimator (default: the scenario's and ``full``), per intermediate view
    k = 1..n-1, the mean distance (px) between the synthesised points and the true images at
    the k-th true pose of the straight path, and that in % of the gripper's width there."""
    sc = inputs.scenario
    arm = arm_named(sc.robot)
    views = sc.planner.views
    q_path = ground_truth.path_joint_angles(
        arm, sc.initial_q, sc.goal_q, views, sc.planner.knot_index
    )
    truth = ground_truth.images_at(arm, inputs.cameras, q_path)  # (n+1, 2, M, 2)
    width = _gripper_width(truth)  # (n+1, 2)
    default = sc.planner.method or DEFAULT_METHOD
    methods = methods or tuple(dict.fromkeys((default, "full")))
    out = {"task": sc.name, "views": views, "joint_angles": q_path.tolist(), "methods": {}}
    for method in methods:
        plan = inputs.plan(method)
        distance = np.linalg.norm(plan.views - truth, axis=-1)  # (n+1, 2, M)
        mean_px = distance.mean(axis=(1, 2))
        share = 100.0 * (distance.mean(axis=2) / width).mean(axis=1)
        out["methods"][method] = {
            "per_view": [
                {
                    "view": k,
                    "mean_px": float(mean_px[k]),
                    "percent_of_width": float(share[k]),
                    "width_px": float(width[k].mean()),
                }  # fmt: skip
                for k in range(1, views)
            ],
            "max_mean_px": float(mean_px[1:views].max()),
            "max_percent_of_width": float(share[1:views].max()),
        }
    return out
