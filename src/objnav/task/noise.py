"""The realistic robot's noise models: actuation, depth and a drifting pose sensor.

Each episode draws from its own generators (:func:`episode_streams`), seeded from the robot
seed, the episode's identity and the reset seed, one stream per model: results do not
depend on how episodes are split over workers, a resumed evaluation draws what the first
run would have drawn, and turning one model on or off leaves the others' draws alone.

*Actuation* (habitat-sim's PyRobot model): a forward move of ``s`` executes ``s + a``
along and ``r`` to the right and turns by ``w``; a turn by ``theta`` executes a small
translation ``(a, r)`` and ``theta + w`` (the error in the commanded direction). Each of
a, r, w is a Gaussian with the table's mean and variance, truncated to its mean +- 3
standard deviations and, for the commanded component, to at least 5% of the command
(the robot always moves a little), then scaled by the multiplier, as in Habitat.

*Depth* (habitat-sim's ``RedwoodDepthNoiseModel``): every pixel reads the depth at a
position jittered by a Gaussian of ``pixel_jitter_std_px``; the depth becomes a disparity
``k / z``, gets Gaussian noise of ``disparity_std`` and is rounded to ``disparity_step``,
so the error grows with the square of the depth (at k = 35.13: 0.8 mm std at 1 m, 2 cm at
5 m, with steps of 9 cm at 5 m); the image border that the Redwood table marks invalid
reads as no return. Habitat also multiplies by that table's per-pixel distortion factors
(a fixed bias of about 0.3% at 1 m to 3% at 9 m, measured from the table) and halves the
resolution; we have no such calibration table and keep the frame's resolution. Depth
stays within the sensor range, and the far limit still means "no return".

*Pose* (Active Neural SLAM): the sensor reads each step's actual body-frame motion plus
its own zero-mean Gaussian error per action and integrates it, so its error accumulates
(a random walk) while the true pose, used for collisions and metrics, stays exact.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from objnav.task.motion import compose
from objnav.task.robot_config import ActuationNoiseConfig, DepthNoiseConfig, PoseNoiseConfig
from objnav.types import Action

# Habitat truncates every draw to mean +- this many standard deviations ...
TRUNCATION_SIGMAS = 3.0
# ... and the commanded component to no less than this fraction of the command.
MIN_PROGRESS_FRACTION = 0.05
# Habitat's sign(x + 1e-8): a zero command counts as positive.
SIGN_EPS = 1e-8
_STANDARD = NormalDist()
Motion = tuple[float, float, float]  # body frame: along m, leftward m, yaw rad (CCW)


@dataclass
class NoiseStreams:
    """One episode's generators, one per model."""

    actuation: np.random.Generator
    depth: np.random.Generator
    pose: np.random.Generator


def episode_streams(robot_seed: int, scene_id: str, episode_id: str, reset_seed: int, resets: int) -> NoiseStreams:
    """Independent generators for one episode; ``resets`` counts unseeded resets since ``reset_seed``."""
    digest = hashlib.sha256(f"{scene_id}\t{episode_id}".encode("utf-8")).digest()
    words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
    seq = np.random.SeedSequence([int(robot_seed), *words, int(reset_seed), int(resets)])
    actuation, depth, pose = (np.random.default_rng(s) for s in seq.spawn(3))
    return NoiseStreams(actuation, depth, pose)


def truncated_normal(rng: np.random.Generator, mean: float, std: float, low: float | None = None) -> float:
    """One draw of N(mean, std) truncated to [max(mean - 3 std, low), mean + 3 std].

    Inverse-CDF sampling: exactly one uniform per draw, so streams stay aligned.
    """
    u = float(rng.random())
    if std == 0.0:
        return mean
    a, b = -TRUNCATION_SIGMAS, TRUNCATION_SIGMAS
    if low is not None:
        a = max(a, (low - mean) / std)
    if a >= b:
        return mean + b * std
    fa, fb = _STANDARD.cdf(a), _STANDARD.cdf(b)
    p = min(max(fa + u * (fb - fa), math.ulp(0.0)), 1.0 - 2**-53)
    return mean + std * _STANDARD.inv_cdf(p)


class ActuationNoise:
    """Executed body-frame motion of a commanded move or turn (see the module docstring)."""

    def __init__(self, cfg: ActuationNoiseConfig) -> None:
        cfg.validate()
        self.cfg = cfg

    def executed(self, forward_m: float, turn_rad: float, rng: np.random.Generator) -> Motion:
        """Motion for a command of ``forward_m`` ahead or ``turn_rad`` CCW (one of them is 0)."""
        c, m = self.cfg, self.cfg.multiplier
        if forward_m != 0.0:
            t_mean, t_var = c.forward_translation_mean_m, c.forward_translation_var_m2
            r_mean, r_var = c.forward_rotation_mean_rad, c.forward_rotation_var_rad2
            along_low, yaw_low = -(1.0 - MIN_PROGRESS_FRACTION) * abs(forward_m), None
        else:
            t_mean, t_var = c.turn_translation_mean_m, c.turn_translation_var_m2
            r_mean, r_var = c.turn_rotation_mean_rad, c.turn_rotation_var_rad2
            along_low, yaw_low = None, -(1.0 - MIN_PROGRESS_FRACTION) * abs(turn_rad)
        along = m * truncated_normal(rng, t_mean[0], math.sqrt(t_var[0]), along_low)
        right = m * truncated_normal(rng, t_mean[1], math.sqrt(t_var[1]))
        yaw = m * truncated_normal(rng, r_mean, math.sqrt(r_var), yaw_low)
        move_sign = math.copysign(1.0, forward_m + SIGN_EPS)
        turn_sign = math.copysign(1.0, turn_rad + SIGN_EPS)
        return (forward_m + move_sign * along, -move_sign * right, turn_rad + turn_sign * yaw)


class DepthNoise:
    """Redwood-style depth errors on (H, W) float32 depth clipped to ``depth_range``."""

    def __init__(self, cfg: DepthNoiseConfig, depth_range: tuple[float, float]) -> None:
        cfg.validate()
        self.cfg = cfg
        self.near, self.far = (float(v) for v in depth_range)
        self._border: dict[tuple[int, int], np.ndarray] = {}

    def border(self, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) bool: pixels in the Redwood table's invalid border (read as no return)."""
        mask = self._border.get(shape)
        if mask is None:
            h, w = shape
            top, bottom, left, right = self.cfg.dropout_border
            mask = np.zeros(shape, dtype=bool)
            mask[:round(top * h)] = True
            mask[h - round(bottom * h):] = True
            mask[:, :round(left * w)] = True
            mask[:, w - round(right * w):] = True
            self._border[shape] = mask
        return mask

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """A noisy copy of ``depth`` (each stage skipped when its setting is 0)."""
        c = self.cfg
        h, w = depth.shape
        out = depth
        jitter = c.pixel_jitter_std_px * c.multiplier
        if jitter > 0.0:
            shift = rng.standard_normal((2, h, w), dtype=np.float32) * np.float32(jitter)
            rows = np.clip(np.rint(np.arange(h, dtype=np.float32)[:, None] + shift[0]), 0, h - 1).astype(np.intp)
            cols = np.clip(np.rint(np.arange(w, dtype=np.float32)[None, :] + shift[1]), 0, w - 1).astype(np.intp)
            out = out[rows, cols]
        sigma = c.disparity_std * c.multiplier
        if sigma > 0.0 or c.disparity_step > 0.0:
            k = np.float32(c.disparity_constant)
            disparity = k / out  # float32 holds a disparity step of 1/8 exactly
            if sigma > 0.0:
                disparity += rng.standard_normal((h, w), dtype=np.float32) * np.float32(sigma)
            if c.disparity_step > 0.0:
                step = np.float32(c.disparity_step)
                disparity = np.rint(disparity / step) * step
            with np.errstate(divide="ignore"):
                noisy = np.where(disparity > 0.0, k / disparity, np.float32(self.far))
            out = np.where(out >= self.far, np.float32(self.far), noisy)
        if any(f > 0.0 for f in c.dropout_border):
            out = np.where(self.border((h, w)), np.float32(self.far), out)
        if out is depth:
            return depth
        return np.clip(out, self.near, self.far).astype(np.float32, copy=False)


class PoseSensor:
    """Odometry in the episode's start frame; exact (reads the true pose) when its noise is 0."""

    def __init__(self, cfg: PoseNoiseConfig) -> None:
        cfg.validate()
        self.cfg = cfg
        stds = (cfg.forward_std, cfg.turn_left_std, cfg.turn_right_std)
        self.active = cfg.enabled and cfg.multiplier > 0.0 and any(v > 0.0 for s in stds for v in s)
        self._std = {Action.MOVE_FORWARD: cfg.forward_std, Action.TURN_LEFT: cfg.turn_left_std,
                     Action.TURN_RIGHT: cfg.turn_right_std}
        self.estimate = np.zeros(3)

    def reset(self) -> None:
        self.estimate = np.zeros(3)

    def update(self, action: Action, actual: Motion, rng: np.random.Generator) -> None:
        """Integrate one step's actual motion as the sensor reads it (STOP reads nothing)."""
        if not self.active or action == Action.STOP:
            return
        error = rng.standard_normal(3) * np.asarray(self._std[action]) * self.cfg.multiplier
        self.estimate = compose(self.estimate, (actual[0] + float(error[0]), actual[1] + float(error[1]),
                                                actual[2] + float(error[2])))
