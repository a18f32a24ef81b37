"""The station's settings in a scenario: the feature source and the simulated arm's servo.

(No ``from __future__ import annotations``: ``yaml_load_typed`` reads the field types.)
"""

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["FEATURE_SOURCES", "RENDERERS", "FeatureConfig", "FeatureSource", "PlantConfig"]

FeatureSource = Literal["projected", "rendered"]
Renderer = Literal["vtk", "gl"]
FEATURE_SOURCES: tuple[str, ...] = get_args(FeatureSource)
RENDERERS: tuple[str, ...] = get_args(Renderer)


def _check_choice(where: str, key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise DrakeIbvsError(f"{where}: {key} must be one of {allowed}, got {value!r}.")


def _check_positive(where: str, key: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0):
        raise DrakeIbvsError(f"{where}: {key} must be > 0, got {value}.")


@dataclass
class FeatureConfig:
    """The feature source: the paper's projected pinhole model or rendered images + blobs.

    Attributes:
        source: "projected" (``ProjectedStereoFeatures``) or "rendered" (two ``RgbdSensor`` s
            and colour-blob extraction, ``StereoFeatureExtractor``).
        renderer: the render engine of rendered features: "vtk" (``RenderEngineVtk``, runs
            headless) or "gl" (``RenderEngineGl``, about twice as fast on a software OpenGL,
            but needs an X display; ``xvfb-run`` gives one to a headless machine).
        noise_px: bound a of the uniform noise U[-a, a] (px; projected only; the paper: 3).
        seed: noise seed (projected only).
        respect_image_bounds: points outside the image are not measured (real cameras); False
            is the paper's simulation convention (projected only).
        round_to_pixels: round to integer pixels (projected only; the paper: yes).
    """

    source: str = "projected"
    renderer: str = "vtk"
    noise_px: float = 3.0
    seed: int = 0
    respect_image_bounds: bool = True
    round_to_pixels: bool = True

    def validate(self, where: str) -> None:
        """Raise :class:`DrakeIbvsError` naming the bad key (``where``: the scenario)."""
        _check_choice(where, "features.source", self.source, FEATURE_SOURCES)
        _check_choice(where, "features.renderer", self.renderer, RENDERERS)
        if not (np.isfinite(self.noise_px) and self.noise_px >= 0):
            raise DrakeIbvsError(f"{where}: features.noise_px must be >= 0, got {self.noise_px}.")
        if self.seed < 0:
            raise DrakeIbvsError(f"{where}: features.seed must be >= 0, got {self.seed}.")
        if self.source == "rendered" and not self.respect_image_bounds:
            raise DrakeIbvsError(
                f"{where}: rendered features cannot be measured outside the image; "
                "features.respect_image_bounds: false (--ignore-image-bounds) needs projected "
                "features."
            )


@dataclass
class PlantConfig:
    """The simulated arm and its joint servo.

    The servo integrates the commanded joint velocity into a desired state [q_d, q_dot_d]
    and tracks it by computed torque (kp = wn^2, kd = 2 zeta wn;
    :func:`drake_ibvs.station.joint_servo.add_joint_servo`).

    Attributes:
        time_step: discrete ``MultibodyPlant`` step (s).
        servo_natural_frequency: wn (rad/s) of the tracking error dynamics.
        servo_damping_ratio: zeta.
    """

    time_step: float = 0.002
    servo_natural_frequency: float = 30.0
    servo_damping_ratio: float = 1.0

    def validate(self, where: str) -> None:
        """Raise :class:`DrakeIbvsError` naming the bad key (``where``: the scenario)."""
        _check_positive(where, "plant.time_step", self.time_step)
        _check_positive(where, "plant.servo_natural_frequency", self.servo_natural_frequency)
        _check_positive(where, "plant.servo_damping_ratio", self.servo_damping_ratio)
