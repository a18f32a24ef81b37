"""The JSON contract of ``drake-ibvs plan``: read a planning request, write a plan."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from drake_ibvs.geometry import DrakeIbvsError, PlanResult, plan_trajectory

#: Keys of the input document; all but `initial` and `goal` are optional.
INPUT_KEYS = (
    "calibration", "initial", "goal", "extra_poses", "views", "knot_index", "method", "image_size",
)  # fmt: skip
REQUIRED_KEYS = ("initial", "goal")


def _stereo(document: Any, name: str) -> np.ndarray:
    """`{"left": [[u, v], ...], "right": [...]}` as a `(2, M, 2)` array."""
    if not isinstance(document, dict) or set(document) != {"left", "right"}:
        raise DrakeIbvsError(f'"{name}" must be an object with exactly the keys "left", "right"')
    left, right = document["left"], document["right"]
    if not isinstance(left, list) or not isinstance(right, list) or len(left) != len(right):
        raise DrakeIbvsError(
            f'"{name}": "left" and "right" must be lists of [u, v] pixels of equal length'
        )
    try:
        array = np.array([left, right], dtype=np.float64)
    except (TypeError, ValueError):
        raise DrakeIbvsError(f'"{name}": every point must be a pair [u, v] of numbers') from None
    if array.ndim != 3 or array.shape[2:] != (2,):
        raise DrakeIbvsError(f'"{name}": every point must be a pair [u, v] of numbers')
    return array


def parse_request(document: Any) -> dict[str, Any]:
    """Keyword arguments for :func:`plan_trajectory` from a decoded input document."""
    if not isinstance(document, dict):
        raise DrakeIbvsError("the input must be a JSON object")
    unknown = sorted(set(document) - set(INPUT_KEYS))
    if unknown:
        raise DrakeIbvsError(f"unknown input keys {unknown}; allowed: {list(INPUT_KEYS)}")
    missing = [key for key in REQUIRED_KEYS if key not in document]
    if missing:
        raise DrakeIbvsError(f"missing input keys {missing}")
    extra = document.get("extra_poses", [])
    if not isinstance(extra, list):
        raise DrakeIbvsError('"extra_poses" must be a list of {"left": ..., "right": ...}')
    method = document.get("method")
    if method is not None and not isinstance(method, str):
        raise DrakeIbvsError(f'"method" must be a string, got {method!r}')
    image_size = document.get("image_size")
    if image_size is not None and not (
        isinstance(image_size, list)
        and len(image_size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in image_size)
    ):
        raise DrakeIbvsError(f'"image_size" must be [width, height] in px > 0, got {image_size!r}')
    return {
        "initial": _stereo(document["initial"], "initial"),
        "goal": _stereo(document["goal"], "goal"),
        "calibration": (
            _stereo(document["calibration"], "calibration") if "calibration" in document else None
        ),
        "extra_poses": [_stereo(pose, f"extra_poses[{i}]") for i, pose in enumerate(extra)],
        "views": document.get("views", 6),  # plan_trajectory checks both
        "knot_index": document.get("knot_index", 0),
        "method": method,
        "image_size": None if image_size is None else tuple(image_size),
    }


def read_request(path: str | Path) -> dict[str, Any]:
    """Parse the input file at `path` (DrakeIbvsError on unreadable or invalid JSON)."""
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise DrakeIbvsError(f"cannot read {path}: {error.strerror}") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise DrakeIbvsError(f"{path} is not valid JSON: {error}") from None
    return parse_request(document)


def _pair(image: np.ndarray) -> dict[str, list[list[float]]]:
    return {"left": image[0].tolist(), "right": image[1].tolist()}


def plan_document(result: PlanResult) -> dict[str, Any]:
    """The output document of a plan (keys as in the CLI contract)."""
    eigenvalues = np.asarray(result.eigenvalues)
    return {
        "views": [_pair(view) for view in result.views],
        "knot_points": {
            "left": result.knot_points[:, 0].tolist(),
            "right": result.knot_points[:, 1].tolist(),
        },
        "rotation_angle_deg": float(np.rad2deg(result.rotation_angle)),
        "rotation_angle_sd_deg": _finite_or_none(np.rad2deg(result.rotation_angle_sd)),
        "view_sd_px": [_finite_or_none(v) for v in result.view_sd_px],
        "eigenvalues": np.column_stack([eigenvalues.real, eigenvalues.imag]).tolist(),
        "fundamental_matrix": result.F.tolist(),
        "projective_motion": result.H.tolist(),
        "method": result.method,
        "reprojection_rms_px": float(result.reprojection_rms_px),
        "epipolar_rms_px": float(result.epipolar_rms_px),
        "kind": result.kind,
        "distortion": _finite_or_none(result.distortion),
        "warnings": list(result.warnings),
    }


def _finite_or_none(value: float) -> float | None:
    """A JSON number, or null where the method gives no value (NaN)."""
    value = float(value)
    return value if np.isfinite(value) else None


def plan_from_file(path: str | Path) -> tuple[PlanResult, dict[str, Any]]:
    """Plan the request in `path`; the result and its output document."""
    result = plan_trajectory(**read_request(path))
    return result, plan_document(result)
