"""The env with the realistic robot's noise on and off: zero noise is bit-identical to none,
noise draws are per episode, motion stays collision-checked, odometry integrates the executed
move in the body frame; and the profiles keep the robot exact unless its overlay is loaded.

The noise models on their own are tested in test_noise.py.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from noise_helpers import LOCOBOT, STEP_M, TURN_RAD
from objnav.agents.adapters import ObservationAdapter, episode_info
from objnav.agents.registry import make_agent
from objnav.config import PROFILES, ConfigError
from objnav.train.config import load_config
from objnav.sim.gltf_io import save_scene
from objnav.task.env import ObjectNavEnv
from objnav.task.episodes import Episode
from objnav.task.motion import Pose2D
from objnav.task.noise import ActuationNoise, PoseSensor, episode_streams
from objnav.task.robot_config import (
    ActuationNoiseConfig,
    DepthNoiseConfig,
    PoseNoiseConfig,
    RobotConfig,
)
from objnav.types import Action
from scenes_helpers import make_room_scene

CFG = load_config("cpu", overrides=["perception.kind=gt"])  # the frontier trace on ground truth: noise, not perception, is tested
SMALL_SIM = dataclasses.replace(CFG.sim, width=32, height=24)  # env tests of motion and pose, not of images


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("noise_scenes")
    rooms = make_room_scene(8.0, 4.0, inner_walls=[((4.0, 0.0), (4.1, 1.5)), ((4.0, 2.5), (4.1, 4.0))],
                            objects=[("chair", (6.5, 3.0, 0.0), (6.9, 3.4, 0.9))], name="rooms")
    save_scene(rooms, root / "rooms.glb")
    return root


def episode(eid: str = "r0", start=(1.025, 1.025), heading: float = 0.3) -> Episode:
    return Episode(eid, "rooms.glb", (start[0], start[1], 0.0), heading, "chair", 6.0, 6.0, None)


def make_env(scenes: Path, robot: RobotConfig, episodes=None, sim=CFG.sim) -> ObjectNavEnv:
    return ObjectNavEnv(episodes or [episode()], scenes, sim_cfg=sim, task_cfg=CFG.task, robot_cfg=robot)


def frontier_trace(env: ObjectNavEnv, steps: int, seed: int = 7, index: int = 0) -> list[tuple]:
    """(true pose, pose obs, depth, rgb, semantic, action) of the frontier agent's first steps."""
    agent = make_agent("frontier", CFG, 0)
    obs, _ = env.reset(seed=seed, options={"episode_index": index})
    adapt = ObservationAdapter.from_env(env)
    agent.reset(episode_info(env, CFG.mapping))
    trace = []
    for _ in range(steps):
        action = int(agent.act(adapt(obs)))
        p = env.agent_pose
        trace.append(((p.x, p.y, p.theta), obs["pose"].copy(), obs["depth"].copy(), obs["rgb"].copy(),
                      obs["semantic"].copy(), action))
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    return trace


def zero_robot() -> RobotConfig:
    return RobotConfig(
        actuation=ActuationNoiseConfig(enabled=True, multiplier=0.0),
        depth=DepthNoiseConfig(enabled=True, multiplier=0.0, disparity_step=0.0, dropout_border=(0, 0, 0, 0)),
        pose=PoseNoiseConfig(enabled=True, multiplier=0.0),
    )


def test_zero_noise_settings_are_bit_identical_to_noise_off(scenes: Path) -> None:
    off = frontier_trace(make_env(scenes, RobotConfig()), 40)
    zero = frontier_trace(make_env(scenes, zero_robot()), 40)
    assert len(off) == len(zero) > 20 and off[-1][5] == Action.STOP  # the whole episode
    for a, b in zip(off, zero):
        assert a[0] == b[0] and a[5] == b[5]
        for x, y in zip(a[1:5], b[1:5]):
            np.testing.assert_array_equal(x, y)
    noisy = frontier_trace(make_env(scenes, LOCOBOT), 40)
    assert any(a[0] != b[0] for a, b in zip(off, noisy))  # the same test sees real noise


def test_noise_is_per_episode_and_leaves_semantics_alone(scenes: Path) -> None:
    eps = [episode("a"), episode("b", start=(2.025, 3.025), heading=-1.0)]
    both = make_env(scenes, LOCOBOT, eps)
    frontier_trace(both, 15, seed=1, index=0)
    after_a = frontier_trace(both, 15, seed=2, index=1)
    alone = frontier_trace(make_env(scenes, LOCOBOT, eps), 15, seed=2, index=1)  # another worker's share
    for a, b in zip(after_a, alone):
        assert a[0] == b[0]
        np.testing.assert_array_equal(a[2], b[2])
    other_seed = frontier_trace(make_env(scenes, LOCOBOT, eps), 15, seed=3, index=1)
    assert any(a[0] != b[0] for a, b in zip(alone, other_seed))
    exact = frontier_trace(make_env(scenes, RobotConfig(), eps), 1, seed=2, index=1)[0]
    first = alone[0]  # same true pose at reset: same RGB and semantics, other depth
    assert first[0] == exact[0]
    np.testing.assert_array_equal(first[3], exact[3])
    np.testing.assert_array_equal(first[4], exact[4])
    assert (first[2] != exact[2]).mean() > 0.3


def test_noisy_motion_still_collides_and_pose_drift_grows(scenes: Path) -> None:
    robot = dataclasses.replace(LOCOBOT, pose=dataclasses.replace(LOCOBOT.pose, multiplier=5.0))
    env = make_env(scenes, robot, sim=dataclasses.replace(CFG.sim, width=32, height=24))
    ep = env.episodes[0]
    grid = env.houses.get(ep.scene_id).navgrid
    start = Pose2D(ep.start_position[0], ep.start_position[1], ep.start_heading)
    drift = np.zeros((8, 2))
    collisions = 0
    for seed in range(len(drift)):
        env.reset(seed=seed, options={"episode_index": 0})
        for t in range(60):  # along the room's bottom wall, then into it
            obs, _, _, _, info = env.step(Action.MOVE_FORWARD if t % 6 else Action.TURN_RIGHT)
            p = env.agent_pose
            assert grid.is_navigable(np.array([p.x, p.y]))
            collisions += info["collided"]
            if t + 1 in (10, 60):
                err = np.hypot(*(obs["pose"][:2] - p.to_frame(start)[:2]))
                drift[seed, 0 if t + 1 == 10 else 1] = err
    assert collisions > 0
    assert drift[:, 1].mean() > 1.5 * drift[:, 0].mean() > 0


def test_odometry_integrates_the_clipped_move_not_the_command(scenes: Path) -> None:
    """Into a wall the sensor reads where the robot went (near-zero sensor error), not 0.25 m a step."""
    tiny = (1e-12, 1e-12, 1e-12)
    robot = RobotConfig(pose=PoseNoiseConfig(enabled=True, forward_std=tiny, turn_left_std=tiny, turn_right_std=tiny))
    assert PoseSensor(robot.pose).active  # the observation is odometry, not the true pose
    start = (1.025, 1.025)
    env = make_env(scenes, robot, [episode(start=start, heading=math.pi)], sim=SMALL_SIM)  # facing the x = 0 wall
    env.reset(seed=0, options={"episode_index": 0})
    collided = []
    for t in range(6):  # 1.025 -> 0.775 -> 0.525 -> 0.275 -> clipped about a radius from the wall
        obs, _, _, _, info = env.step(Action.MOVE_FORWARD)
        collided.append(info["collided"])
        p = env.agent_pose
        # Start frame facing world -x: x = 1.025 - world x, y = 1.025 - world y.
        true = (start[0] - p.x, start[1] - p.y, 0.0)
        np.testing.assert_allclose(obs["pose"], true, atol=1e-6)
    assert collided == [False] * 3 + [True] * 3
    grid = env.houses.get(env.episodes[0].scene_id).navgrid
    sample = grid.cell_m / 4  # the segment sampling of objnav.task.motion
    assert grid.is_navigable(np.array([p.x, p.y])) and not grid.is_navigable(np.array([p.x - sample, p.y]))
    assert 0.18 - grid.cell_m <= p.x < 0.275 - sample and p.y == pytest.approx(start[1], abs=1e-9)
    assert obs["pose"][0] <= start[0] - (0.18 - grid.cell_m) < 6 * STEP_M - 0.6  # the commands would read 1.5 m


def test_env_moves_by_the_executed_actuation_in_the_body_frame(scenes: Path) -> None:
    """The true pose follows the episode's own actuation draws: along, leftward and yaw, signs included."""
    robot = RobotConfig(seed=11, actuation=LOCOBOT.actuation)  # depth and pose exact
    env = make_env(scenes, robot, sim=SMALL_SIM)
    ep, seed = env.episodes[0], 5
    env.reset(seed=seed, options={"episode_index": 0})
    rng = episode_streams(robot.seed, ep.scene_id, ep.episode_id, seed, 0).actuation  # the env's first reset
    model = ActuationNoise(robot.actuation)
    x, y, h = ep.start_position[0], ep.start_position[1], ep.start_heading
    plan = [(Action.MOVE_FORWARD, STEP_M, 0.0), (Action.TURN_LEFT, 0.0, TURN_RAD),
            (Action.MOVE_FORWARD, STEP_M, 0.0), (Action.TURN_RIGHT, 0.0, -TURN_RAD)]
    for action, forward, turn in plan:  # in the open: nothing clips the motion
        a, l, w = model.executed(forward, turn, rng)
        assert abs(l) > 1e-3 and abs(w - turn) > 1e-3  # the draws exercise the sideways and yaw errors
        x, y, h = x + math.cos(h) * a - math.sin(h) * l, y + math.sin(h) * a + math.cos(h) * l, h + w
        _, _, _, _, info = env.step(action)
        p = env.agent_pose
        assert not info["collided"]
        assert (p.x, p.y) == pytest.approx((x, y), abs=1e-9)
        assert math.remainder(p.theta - h, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_profiles_keep_the_robot_exact_and_the_overlay_turns_it_on() -> None:
    for profile in PROFILES:
        robot = load_config(profile).robot
        assert not (robot.actuation.enabled or robot.depth.enabled or robot.pose.enabled)
    assert LOCOBOT.actuation.enabled and LOCOBOT.depth.enabled and LOCOBOT.pose.enabled
    assert LOCOBOT.actuation.multiplier == 0.5  # the Habitat Challenge 2020 robot
    with pytest.raises(ConfigError, match="robot.depth: multiplier"):
        load_config("cpu", overrides=["robot.depth.multiplier=-1"])
