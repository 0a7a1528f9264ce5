"""The realistic robot's noise models against their settings: actuation, depth and the pose sensor.

Expected moments are computed independently of :mod:`objnav.task.noise`: truncated normals
with scipy.stats.truncnorm, quantised disparities from the normal CDF, odometry drift of
a straight drive as a sum of independent errors (std grows as sqrt(steps)).
The env with the noise on and off is tested in test_noise_env.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from noise_helpers import LOCOBOT, STEP_M, TURN_RAD
from objnav.task.noise import ActuationNoise, DepthNoise, PoseSensor, truncated_normal
from objnav.task.robot_config import ActuationNoiseConfig, DepthNoiseConfig, PoseNoiseConfig
from objnav.types import Action

DRAWS = 20000
SE_TOLERANCE = 4.5  # standard errors allowed between an empirical moment and its expectation
NEAR, FAR = 0.5, 5.0
EDGE_SIDE_PX, EDGE_LENGTH_PX = 8, 20000  # a depth edge between two 8-pixel bands, 20000 pixels long


def truncnorm_moments(mean: float, var: float, low: float | None = None) -> tuple[float, float]:
    """Mean and std of N(mean, var) truncated to [max(mean - 3 std, low), mean + 3 std]."""
    std = math.sqrt(var)
    a = -3.0 if low is None else max(-3.0, (low - mean) / std)
    dist = stats.truncnorm(a, 3.0, loc=mean, scale=std)
    return float(dist.mean()), float(dist.std())


def assert_moments(samples: np.ndarray, mean: float, std: float) -> None:
    """Mean and std within SE_TOLERANCE standard errors (a Gaussian's std has SE std / sqrt(2n))."""
    n = len(samples)
    assert abs(samples.mean() - mean) < SE_TOLERANCE * std / math.sqrt(n) + 1e-12
    assert samples.std() == pytest.approx(std, rel=SE_TOLERANCE / math.sqrt(2 * n))


# ------------------------------------------------------------------ actuation
def test_truncated_normal_respects_bounds_and_zero_std() -> None:
    rng = np.random.default_rng(0)
    x = np.array([truncated_normal(rng, 1.0, 2.0, low=0.5) for _ in range(DRAWS)])
    assert x.min() >= 0.5 and x.max() <= 7.0
    assert_moments(x, *truncnorm_moments(1.0, 4.0, low=0.5))
    assert truncated_normal(rng, 0.3, 0.0) == 0.3


@pytest.mark.parametrize("command", ["forward", "left", "right"])
def test_actuation_noise_moments_match_the_locobot_table(command: str) -> None:
    cfg = LOCOBOT.actuation
    model, rng, m = ActuationNoise(cfg), np.random.default_rng(1), cfg.multiplier
    forward, turn = (STEP_M, 0.0) if command == "forward" else (0.0, TURN_RAD if command == "left" else -TURN_RAD)
    motion = np.array([model.executed(forward, turn, rng) for _ in range(DRAWS)])
    if command == "forward":
        along = truncnorm_moments(cfg.forward_translation_mean_m[0], cfg.forward_translation_var_m2[0], -0.95 * STEP_M)
        right = truncnorm_moments(cfg.forward_translation_mean_m[1], cfg.forward_translation_var_m2[1])
        yaw = truncnorm_moments(cfg.forward_rotation_mean_rad, cfg.forward_rotation_var_rad2)
        assert_moments(motion[:, 0] - STEP_M, m * along[0], m * along[1])
        assert_moments(motion[:, 2], m * yaw[0], m * yaw[1])  # Habitat: forward steps drift CCW
    else:
        along = truncnorm_moments(cfg.turn_translation_mean_m[0], cfg.turn_translation_var_m2[0])
        right = truncnorm_moments(cfg.turn_translation_mean_m[1], cfg.turn_translation_var_m2[1])
        yaw = truncnorm_moments(cfg.turn_rotation_mean_rad, cfg.turn_rotation_var_rad2, -0.95 * TURN_RAD)
        overshoot = (motion[:, 2] - turn) * np.sign(turn)  # turns overshoot either way
        assert_moments(overshoot, m * yaw[0], m * yaw[1])
        assert_moments(motion[:, 0], m * along[0], m * along[1])
    assert_moments(-motion[:, 1], m * right[0], m * right[1])  # the table's lateral axis points right


def test_actuation_always_progresses_and_zero_multiplier_is_exact() -> None:
    wild = ActuationNoiseConfig(enabled=True, multiplier=1.0, forward_translation_var_m2=(1.0, 0.0),
                                turn_rotation_var_rad2=4.0)
    model, rng = ActuationNoise(wild), np.random.default_rng(2)
    along = np.array([model.executed(STEP_M, 0.0, rng)[0] for _ in range(2000)])
    yaw = np.array([model.executed(0.0, -TURN_RAD, rng)[2] for _ in range(2000)])
    assert along.min() >= 0.05 * STEP_M - 1e-12 and yaw.max() <= -0.05 * TURN_RAD + 1e-12
    exact = ActuationNoise(dataclasses.replace(LOCOBOT.actuation, multiplier=0.0))
    assert exact.executed(STEP_M, 0.0, rng) == (STEP_M, 0.0, 0.0)
    assert exact.executed(0.0, TURN_RAD, rng) == (0.0, 0.0, TURN_RAD)


# ------------------------------------------------------------------ depth
def quantised_depth_moments(z: float, cfg: DepthNoiseConfig) -> tuple[float, float]:
    """Exact mean and std of k / (step * round((k / z + N(0, s)) / step))."""
    k, s, q = cfg.disparity_constant, cfg.disparity_std * cfg.multiplier, cfg.disparity_step
    centre = round(k / z / q)
    n = np.arange(centre - 20, centre + 21)
    p = stats.norm.cdf(((n + 0.5) * q - k / z) / s) - stats.norm.cdf(((n - 0.5) * q - k / z) / s)
    values = np.clip(k / (n * q), NEAR, FAR)
    mean = float((p * values).sum())
    return mean, float(math.sqrt((p * (values - mean) ** 2).sum()))


def flat(z: float, shape=(120, 160)) -> np.ndarray:
    return np.full(shape, z, dtype=np.float32)


@pytest.mark.parametrize("z", [0.9, 2.5, 4.2])
def test_depth_disparity_noise_grows_with_depth_as_set(z: float) -> None:
    plain = DepthNoiseConfig(enabled=True, disparity_step=0.0, pixel_jitter_std_px=0.0, dropout_border=(0, 0, 0, 0))
    rng = np.random.default_rng(3)
    out = DepthNoise(plain, (NEAR, FAR)).apply(flat(z), rng).astype(np.float64)
    k = plain.disparity_constant
    assert_moments((k / out - k / z).ravel(), 0.0, plain.disparity_std)  # Gaussian in disparity space
    quantised = dataclasses.replace(plain, disparity_step=DepthNoiseConfig().disparity_step)
    out = DepthNoise(quantised, (NEAR, FAR)).apply(flat(z), rng).astype(np.float64).ravel()
    mean, std = quantised_depth_moments(z, quantised)
    assert abs(out.mean() - mean) < SE_TOLERANCE * std / math.sqrt(out.size) + 1e-6
    assert out.std() == pytest.approx(std, rel=0.05, abs=1e-6)
    steps = np.unique(k / out)  # every reading is a whole number of disparity steps
    assert np.allclose(steps / quantised.disparity_step, np.rint(steps / quantised.disparity_step), atol=1e-4)


def test_depth_noise_keeps_the_range_no_return_and_drops_the_border() -> None:
    rng = np.random.default_rng(4)
    depth = np.linspace(1.0, 4.5, 120, dtype=np.float32)[:, None].repeat(160, axis=1)  # a floor
    depth[:, 60:70] = FAR  # no return (open doorway)
    depth[50:60] = NEAR  # too close
    model = DepthNoise(LOCOBOT.depth, (NEAR, FAR))
    out = model.apply(depth, rng)
    assert out.dtype == np.float32 and out.shape == depth.shape
    assert out.min() >= NEAR and out.max() <= FAR
    border = model.border(depth.shape)
    # 3 rows at the top and bottom, 2 columns left and 8 right of 120 x 160.
    assert border.sum() == 120 * 160 - (120 - 3 - 3) * (160 - 2 - 8)
    assert (out[border] == FAR).all()
    inner = ~border
    # A no-return pixel stays so unless the jitter made it read a neighbour (a 1 px shift).
    far_block = np.zeros_like(border)
    far_block[:, 61:69] = True
    far_block[49:61] = False
    assert (out[far_block & inner] == FAR).all()
    smooth = inner & ~far_block & (depth < 2.0)
    smooth[48:62] = False
    smooth[:, 58:72] = False
    assert np.abs(out - depth)[smooth].max() < 0.1


def test_pixel_jitter_reads_across_an_edge_as_often_as_set() -> None:
    plain = DepthNoiseConfig(enabled=True, disparity_std=0.0, disparity_step=0.0, dropout_border=(0, 0, 0, 0))
    depth = np.where(np.arange(400)[None, :] < 200, 1.0, 2.0).astype(np.float32).repeat(400, axis=0)
    out = DepthNoise(plain, (NEAR, FAR)).apply(depth, np.random.default_rng(5))
    expected = stats.norm.sf(0.5 / plain.pixel_jitter_std_px)  # the shift rounds to +1 column
    crossed = (out[1:-1, 199] == 2.0).mean()
    assert crossed == pytest.approx(expected, abs=SE_TOLERANCE * math.sqrt(expected / 398))
    assert set(np.unique(out)) == {1.0, 2.0}


def edge_crossings(cfg: DepthNoiseConfig, axis: int) -> np.ndarray:
    """Whether each pixel beside a 1 m | 2 m edge across ``axis`` reads the other side's depth.

    The edge lies between indices EDGE_SIDE_PX - 1 and EDGE_SIDE_PX of ``axis``; the depth is
    constant along the other axis, so only the jitter along ``axis`` can cross it.
    """
    bands = np.where(np.arange(2 * EDGE_SIDE_PX) < EDGE_SIDE_PX, 1.0, 2.0).astype(np.float32)
    depth = np.repeat(bands[:, None], EDGE_LENGTH_PX, axis=1)  # the edge across rows
    if axis == 1:
        depth = np.ascontiguousarray(depth.T)
    out = DepthNoise(cfg, (NEAR, FAR)).apply(depth, np.random.default_rng(6 + axis))
    assert set(np.unique(out)) == {1.0, 2.0}
    if axis == 1:
        out = out.T
    return np.concatenate([out[EDGE_SIDE_PX - 1] == 2.0, out[EDGE_SIDE_PX] == 1.0])


@pytest.mark.parametrize("axis, multiplier", [(0, 1.0), (0, 2.0), (1, 2.0)])
def test_pixel_jitter_moves_rows_too_and_scales_with_the_multiplier(axis: int, multiplier: float) -> None:
    """Each axis has its own jitter of pixel_jitter_std_px * multiplier (std 0.25 px here).

    A pixel next to the edge reads the other side when its shift rounds past it, shift > 0.5
    px (towards the edge): P = norm.sf(0.5 / (0.25 m)) = 0.0228 at m = 1, 0.159 at m = 2.
    """
    plain = DepthNoiseConfig(enabled=True, multiplier=multiplier, disparity_std=0.0, disparity_step=0.0,
                             dropout_border=(0, 0, 0, 0))
    crossed = edge_crossings(plain, axis)
    expected = stats.norm.sf(0.5 / (multiplier * plain.pixel_jitter_std_px))
    assert expected == pytest.approx({1.0: 0.02275, 2.0: 0.15866}[multiplier], abs=1e-5)
    se = math.sqrt(expected * (1.0 - expected) / crossed.size)  # Bernoulli pixels, independent shifts
    assert crossed.mean() == pytest.approx(expected, abs=SE_TOLERANCE * se)


def test_depth_multiplier_scales_the_disparity_noise() -> None:
    """Multiplier 2 doubles the disparity error: std 2 * 0.027778 = 0.055556 at any depth."""
    doubled = DepthNoiseConfig(enabled=True, multiplier=2.0, disparity_step=0.0, pixel_jitter_std_px=0.0,
                               dropout_border=(0, 0, 0, 0))
    z, k = 2.5, doubled.disparity_constant
    out = DepthNoise(doubled, (NEAR, FAR)).apply(flat(z), np.random.default_rng(8)).astype(np.float64)
    assert_moments((k / out - k / z).ravel(), 0.0, 2.0 * doubled.disparity_std)


# ------------------------------------------------------------------ pose sensor
def test_odometry_drift_is_a_random_walk_of_the_set_errors() -> None:
    cfg = PoseNoiseConfig(enabled=True, multiplier=2.0, forward_std=(0.003, 0.002, 0.0))
    runs, steps = 1000, 64
    errors = np.empty((runs, steps, 3))
    for r in range(runs):
        sensor, rng = PoseSensor(cfg), np.random.default_rng(100 + r)
        for t in range(steps):
            sensor.update(Action.MOVE_FORWARD, (STEP_M, 0.0, 0.0), rng)
            errors[r, t] = sensor.estimate - (STEP_M * (t + 1), 0.0, 0.0)
    for n in (4, 16, 64):
        for axis, std in ((0, 0.003), (1, 0.002)):
            assert_moments(errors[:, n - 1, axis], 0.0, 2.0 * std * math.sqrt(n))
    assert (errors[:, :, 2] == 0).all()
    stopped = PoseSensor(cfg)
    stopped.update(Action.STOP, (0.0, 0.0, 0.0), np.random.default_rng(0))
    assert (stopped.estimate == 0).all()
    assert not PoseSensor(dataclasses.replace(cfg, multiplier=0.0)).active


def test_odometry_error_is_added_in_the_body_frame() -> None:
    """Facing world +y, the forward axis's error is a random walk along world y, none along x."""
    sigma, runs, steps = 0.003, 1000, 16
    cfg = PoseNoiseConfig(enabled=True, forward_std=(sigma, 0.0, 0.0), turn_left_std=(0.0, 0.0, 0.0))
    errors = np.empty((runs, steps, 3))
    for r in range(runs):
        sensor, rng = PoseSensor(cfg), np.random.default_rng(200 + r)
        for _ in range(3):  # exact turns to heading pi/2
            sensor.update(Action.TURN_LEFT, (0.0, 0.0, TURN_RAD), rng)
        for t in range(steps):
            sensor.update(Action.MOVE_FORWARD, (STEP_M, 0.0, 0.0), rng)
            errors[r, t] = sensor.estimate - (0.0, STEP_M * (t + 1), math.pi / 2)
    assert np.abs(errors[:, :, 0]).max() < 1e-9  # world x: cos(pi/2) of the along error
    assert np.abs(errors[:, :, 2]).max() < 1e-12
    for n in (1, 4, 16):
        assert_moments(errors[:, n - 1, 1], 0.0, sigma * math.sqrt(n))


def test_turn_yaw_errors_follow_the_left_and_right_settings() -> None:
    """Left and right turns have their own yaw stds: n turns drift by sigma_turn * sqrt(n)."""
    s_left, s_right, runs, turns = 0.001, 0.003, 2000, 12
    cfg = PoseNoiseConfig(enabled=True, forward_std=(0.0, 0.0, 0.0), turn_left_std=(0.0, 0.0, s_left),
                          turn_right_std=(0.0, 0.0, s_right))
    for action, turn, sigma in ((Action.TURN_LEFT, TURN_RAD, s_left), (Action.TURN_RIGHT, -TURN_RAD, s_right)):
        yaw = np.empty(runs)
        for r in range(runs):
            sensor, rng = PoseSensor(cfg), np.random.default_rng(300 + r)
            for _ in range(turns):
                sensor.update(action, (0.0, 0.0, turn), rng)
            assert (sensor.estimate[:2] == 0).all()
            yaw[r] = math.remainder(sensor.estimate[2] - turns * turn, 2 * math.pi)  # 12 turns: a full circle
        assert_moments(yaw, 0.0, sigma * math.sqrt(turns))
