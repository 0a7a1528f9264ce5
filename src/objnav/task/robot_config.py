"""Settings of the realistic robot: actuation noise, depth noise and a drifting pose sensor.

All three are off by default and in both profiles (the paper's agent moves exactly, sees
exact depth and knows its pose). ``src/objnav/configs/robot_locobot.yaml`` turns them on
with the values below. Every default is a published LoCoBot figure:

- actuation: habitat-sim's PyRobot noise model (``habitat_sim/agent/controls/
  pyrobot_noisy_controls.py``, parameters contributed from PyRobot, Murali et al. 2019),
  robot ``LoCoBot``, controller ``Proportional``, ``noise_multiplier`` 0.5: the robot of
  the Habitat Challenge 2020 PointNav track (``habitat-challenge/configs/
  challenge_pointnav2020.local.rgbd.yaml``). Means and variances are that table's, in m
  and rad; the lateral axis points to the robot's right, as there.
- depth: habitat-sim's ``RedwoodDepthNoiseModel`` (after the Redwood dataset's
  ``simdepth.py``, Choi et al. 2015): disparity ``k / z`` with Gaussian noise, quantised to
  1/8 disparity, a 0.25 px jitter of where each pixel reads, and the invalid border of the
  Redwood distortion table as dropouts (see :mod:`objnav.task.noise`).
- pose: Active Neural SLAM's LoCoBot odometry models (Chaplot et al. 2020,
  ``noise_models/sensor_noise_{fwd,left,right}.pkl``), Gaussian mixtures fitted per
  action, here as one zero-mean Gaussian each with the mixture's standard deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# Habitat's PyRobot table, LoCoBot / Proportional: (along, rightward) m, yaw rad.
LOCOBOT_FORWARD_TRANSLATION_MEAN_M = (0.017, 0.042)
LOCOBOT_FORWARD_TRANSLATION_VAR_M2 = (0.007, 0.023)
LOCOBOT_FORWARD_ROTATION_MEAN_RAD = 0.031
LOCOBOT_FORWARD_ROTATION_VAR_RAD2 = 0.026
LOCOBOT_TURN_TRANSLATION_MEAN_M = (0.001, 0.005)
LOCOBOT_TURN_TRANSLATION_VAR_M2 = (0.001, 0.004)
LOCOBOT_TURN_ROTATION_MEAN_RAD = 0.043
LOCOBOT_TURN_ROTATION_VAR_RAD2 = 0.017
HABITAT_CHALLENGE_NOISE_MULTIPLIER = 0.5

# RedwoodDepthNoiseModel (habitat-sim, after Redwood's simdepth.py).
REDWOOD_DISPARITY_CONSTANT = 35.130  # disparity = constant / depth (m)
REDWOOD_DISPARITY_STD = 0.027778  # Gaussian noise on the disparity (1/36)
REDWOOD_DISPARITY_STEP = 0.125  # disparities are rounded to 1/8
REDWOOD_PIXEL_JITTER_STD_PX = 0.25  # where a pixel reads its depth, per axis
# Fraction of the image (top, bottom, left, right) whose entries in habitat-sim's
# redwood-depth-dist-model.npy (80 x 80 blocks of a 640x480 Kinect) are 0, i.e. read as
# no return: 2, 2, 1 and 4 blocks of 80.
REDWOOD_DROPOUT_BORDER = (2 / 80, 2 / 80, 1 / 80, 4 / 80)

# Active Neural SLAM's sensor_noise_*.pkl, standard deviation of each mixture:
# (along m, leftward m, yaw rad; the yaw converted from the pickles' degrees).
ANS_FORWARD_STD = (0.00273, 0.00231, 3.90e-5)
ANS_TURN_LEFT_STD = (0.00144, 0.00156, 1.459e-3)
ANS_TURN_RIGHT_STD = (0.00149, 0.00153, 1.456e-3)


def _check(cfg: object, name: str, length: int | None = None, signed: bool = False) -> None:
    """``cfg.name`` is a finite non-negative number, or ``length`` of them (``signed``: any
    finite number, as a mean may be; NaN or infinity is never a setting)."""
    value = getattr(cfg, name)
    values = (value,) if length is None else tuple(value)
    if (length is not None and len(values) != length) or any(
            not math.isfinite(v) or (v < 0 and not signed) for v in values):
        kind = "finite" if signed else "finite non-negative"
        what = f"a {kind} number" if length is None else f"{length} {kind} numbers"
        raise ValueError(f"{name} must be {what}, got {value!r}")


@dataclass
class ActuationNoiseConfig:
    """Gaussian error on each executed move and turn (habitat-sim's PyRobot model)."""

    enabled: bool = False
    multiplier: float = HABITAT_CHALLENGE_NOISE_MULTIPLIER
    forward_translation_mean_m: tuple[float, float] = LOCOBOT_FORWARD_TRANSLATION_MEAN_M
    forward_translation_var_m2: tuple[float, float] = LOCOBOT_FORWARD_TRANSLATION_VAR_M2
    forward_rotation_mean_rad: float = LOCOBOT_FORWARD_ROTATION_MEAN_RAD
    forward_rotation_var_rad2: float = LOCOBOT_FORWARD_ROTATION_VAR_RAD2
    turn_translation_mean_m: tuple[float, float] = LOCOBOT_TURN_TRANSLATION_MEAN_M
    turn_translation_var_m2: tuple[float, float] = LOCOBOT_TURN_TRANSLATION_VAR_M2
    turn_rotation_mean_rad: float = LOCOBOT_TURN_ROTATION_MEAN_RAD
    turn_rotation_var_rad2: float = LOCOBOT_TURN_ROTATION_VAR_RAD2

    def validate(self) -> None:
        for name in ("forward_translation_mean_m", "turn_translation_mean_m"):
            if len(getattr(self, name)) != 2:
                raise ValueError(f"{name} must be [along, rightward], got {getattr(self, name)!r}")
            _check(self, name, 2, signed=True)
        for name in ("forward_rotation_mean_rad", "turn_rotation_mean_rad"):
            _check(self, name, signed=True)
        for name in ("multiplier", "forward_rotation_var_rad2", "turn_rotation_var_rad2"):
            _check(self, name)
        _check(self, "forward_translation_var_m2", 2)
        _check(self, "turn_translation_var_m2", 2)


@dataclass
class DepthNoiseConfig:
    """Kinect-like depth errors (habitat-sim's RedwoodDepthNoiseModel, without its table)."""

    enabled: bool = False
    multiplier: float = 1.0  # scales the jitter and the disparity noise, as Habitat's
    disparity_constant: float = REDWOOD_DISPARITY_CONSTANT
    disparity_std: float = REDWOOD_DISPARITY_STD
    disparity_step: float = REDWOOD_DISPARITY_STEP  # 0: no quantisation
    pixel_jitter_std_px: float = REDWOOD_PIXEL_JITTER_STD_PX
    dropout_border: tuple[float, float, float, float] = REDWOOD_DROPOUT_BORDER

    def validate(self) -> None:
        if not 0 < self.disparity_constant < math.inf:
            raise ValueError(f"disparity_constant must be a finite positive number, got {self.disparity_constant}")
        for name in ("multiplier", "disparity_std", "disparity_step", "pixel_jitter_std_px"):
            _check(self, name)
        _check(self, "dropout_border", 4)
        top, bottom, left, right = self.dropout_border
        if top + bottom >= 1 or left + right >= 1:
            raise ValueError(f"dropout_border [top, bottom, left, right] leaves no image: {list(self.dropout_border)}")


@dataclass
class PoseNoiseConfig:
    """Odometry that integrates each step's actual motion plus Gaussian error (Active Neural SLAM)."""

    enabled: bool = False
    multiplier: float = 1.0  # Active Neural SLAM's --noise_level
    forward_std: tuple[float, float, float] = ANS_FORWARD_STD
    turn_left_std: tuple[float, float, float] = ANS_TURN_LEFT_STD
    turn_right_std: tuple[float, float, float] = ANS_TURN_RIGHT_STD

    def validate(self) -> None:
        _check(self, "multiplier")
        for name in ("forward_std", "turn_left_std", "turn_right_std"):
            _check(self, name, 3)


@dataclass
class RobotConfig:
    """The robot's imperfections; ``seed`` is mixed into every episode's noise streams."""

    seed: int = 0
    actuation: ActuationNoiseConfig = field(default_factory=ActuationNoiseConfig)
    depth: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    pose: PoseNoiseConfig = field(default_factory=PoseNoiseConfig)

    def validate(self) -> None:
        if self.seed < 0:
            raise ValueError(f"robot.seed must be >= 0, got {self.seed}")
        self.actuation.validate()
        self.depth.validate()
        self.pose.validate()
