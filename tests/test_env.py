"""ObjectNavEnv on hand-built rooms: motion, collisions, pose, metrics and gymnasium checks.

Geometry used below (5 cm grid aligned to multiples of 5 cm, agent radius 0.18 m): starts
and goals sit on cell centres (x.x25), far enough from walls that they are navigable.
"""

import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from objnav.sim.config import SimConfig
from objnav.sim.gltf_io import save_scene
from objnav.task.config import TaskConfig
from objnav.task.env import ObjectNavEnv
from objnav.task.episodes import Episode
from objnav.task.vector import assign_houses, make_vector_env
from objnav.types import Action
from scenes_helpers import make_room_scene

F, L, R, STOP = Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT, Action.STOP
SIM = SimConfig(width=32, height=24, rgb_noise=0.0)
CORRIDOR_START = (0.525, 0.625, 0.0)  # a cell centre, in line with the chair
# Corridor: chair footprint starts in the cell [5.5, 5.55) (centre 5.525); the success region
# on the agent's row starts 1.0 m before it, at cell centre 4.525: 4.0 m from the start.
CORRIDOR_L = 4.0


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("scenes")
    corridor = make_room_scene(6.0, 1.25, objects=[("chair", (5.51, 0.41, 0.0), (5.9, 0.84, 0.9))], name="corridor")
    room = make_room_scene(5.0, 5.0, objects=[("chair", (4.01, 4.01, 0.0), (4.49, 4.49, 0.9))], name="room")
    save_scene(corridor, root / "corridor.glb")
    save_scene(room, root / "room.glb")
    return root


def ep(eid: str, scene: str = "corridor.glb", start=CORRIDOR_START, heading: float = 0.0) -> Episode:
    return Episode(eid, scene, start, heading, "chair", 4.0, 4.0, None)


def make_env(scenes: Path, episodes, **task) -> ObjectNavEnv:
    return ObjectNavEnv(episodes, scenes, sim_cfg=SIM, task_cfg=TaskConfig(**task))


def run(env: ObjectNavEnv, actions) -> tuple[list[float], dict, bool, bool]:
    rewards, info, term, trunc = [], {}, False, False
    for a in actions:
        _, r, term, trunc, info = env.step(a)
        rewards.append(r)
    return rewards, info, term, trunc


def test_straight_corridor_success_spl_one(scenes: Path) -> None:
    env = make_env(scenes, [ep("c0")])
    _, info = env.reset()
    assert info["start_distance"] == pytest.approx(CORRIDOR_L, abs=0.03)
    rewards, info, term, trunc = run(env, [F] * 16 + [STOP])
    assert term and not trunc
    assert info["success"] == 1.0 and info["dts"] == 0.0 and info["collisions"] == 0
    assert info["path_length"] == pytest.approx(4.0)
    assert info["spl"] == pytest.approx(1.0, abs=0.01)
    # Rewards are the decrease of the distance: they sum to start minus final distance.
    assert sum(rewards) == pytest.approx(info["start_distance"], abs=1e-6)
    assert env.agent_pose.x == pytest.approx(4.525)


def test_detour_spl_by_hand(scenes: Path) -> None:
    # Open 5x5 room, chair footprint [4.025, 4.475]^2 (cell centres). From (0.525, 0.525) the
    # region's nearest point is 1 m short of the corner (4.025, 4.025): l = 3.5 sqrt(2) - 1.
    # The agent walks 3.5 m east, turns left three times (90 deg), walks 2.75 m north.
    env = make_env(scenes, [ep("r0", "room.glb", (0.525, 0.525, 0.0), 0.0)])
    _, info = env.reset()
    l_hand = 3.5 * math.sqrt(2.0) - 1.0
    assert info["start_distance"] == pytest.approx(l_hand, abs=0.05)
    _, info, _, _ = run(env, [F] * 14 + [L] * 3 + [F] * 11 + [STOP])
    assert env.agent_pose.x == pytest.approx(4.025) and env.agent_pose.y == pytest.approx(3.275)
    assert info["success"] == 1.0 and info["path_length"] == pytest.approx(6.25)
    assert info["spl"] == pytest.approx(info["start_distance"] / 6.25)
    assert info["spl"] == pytest.approx(l_hand / 6.25, abs=0.01)


def test_failed_episode_truncated_with_dts(scenes: Path) -> None:
    env = make_env(scenes, [ep("c0")], max_episode_steps=4)
    env.reset()
    _, info, term, trunc = run(env, [F] * 4)
    assert trunc and not term
    assert info["success"] == 0.0 and info["spl"] == 0.0
    assert info["dts"] == pytest.approx(CORRIDOR_L - 1.0, abs=0.03)
    # SoftSPL = (1 - d_T / d_0) * l / max(p, l) = (1 - 3/4) * 1.
    assert info["softspl"] == pytest.approx(0.25, abs=0.01)



def test_episode_result_is_the_final_info_typed(scenes: Path) -> None:
    """What evaluation logs and training records read: the same values as the last info."""
    from objnav.task.metrics import Outcome

    env = make_env(scenes, [ep("c0")], max_episode_steps=4)
    with pytest.raises(RuntimeError, match="reset"):
        env.episode_result()
    env.reset()
    _, info, _, trunc = run(env, [F] * 4)
    result = env.episode_result()
    assert trunc and result.steps == 4 and result.path_length_m == pytest.approx(1.0)
    assert (result.episode_id, result.scene_id, result.category) == ("c0", "corridor.glb", "chair")
    assert result.success is False and result.called_stop is False and result.outcome is Outcome.TIMEOUT_EXPLORING
    assert result.softspl == pytest.approx(0.25, abs=0.01)  # as in the test above, by hand
    assert (result.spl, result.dts, result.collisions, result.start_distance_m, result.target_seen) == (
        info["spl"], info["dts"], info["collisions"], info["start_distance"], info["target_seen"])
    assert result.outcome.value == info["outcome"]

@pytest.mark.parametrize("protocol", ["end", "stop"])
def test_stop_outside_fails_and_inside_depends_on_protocol(scenes: Path, protocol: str) -> None:
    env = make_env(scenes, [ep("c0")], success_protocol=protocol, max_episode_steps=16)
    env.reset()
    _, info, term, _ = run(env, [STOP])
    assert term and info["success"] == 0.0 and info["dts"] == pytest.approx(CORRIDOR_L, abs=0.03)
    env.reset()
    _, info, term, trunc = run(env, [F] * 16)  # ends inside the region without STOP
    assert trunc and not term and info["dts"] == 0.0
    assert info["success"] == (1.0 if protocol == "end" else 0.0)


def test_forward_into_wall_is_blocked_and_counted(scenes: Path) -> None:
    env = make_env(scenes, [ep("c0", heading=math.pi)])  # facing the wall at x = 0
    env.reset()
    _, info, _, _ = run(env, [F])  # 0.525 -> 0.275, free
    assert info["collisions"] == 0 and info["path_length"] == pytest.approx(0.25)
    _, info, _, _ = run(env, [F])  # stops at the last navigable point, about a radius from x = 0
    assert info["collided"] and info["collisions"] == 1
    x = env.agent_pose.x
    grid = env.houses.get("corridor.glb").navgrid
    step = grid.cell_m / 4  # the segment sampling of objnav.task.motion
    assert grid.is_navigable(np.array([x, 0.625])) and not grid.is_navigable(np.array([x - step, 0.625]))
    assert 0.18 - grid.cell_m <= x < 0.275 - step
    assert info["path_length"] == pytest.approx(0.25 + 0.275 - x)
    length = info["path_length"]
    _, info, _, _ = run(env, [F, F])
    assert info["collisions"] == 3 and info["path_length"] == length and env.agent_pose.x == x


def test_sliding_moves_along_the_wall(scenes: Path) -> None:
    start = (0.275, 0.625, 0.0)
    heading = math.radians(150.0)  # into the x = 0 wall, and a bit towards +y
    plain = make_env(scenes, [ep("c0", start=start, heading=heading)])
    slide = make_env(scenes, [ep("c0", start=start, heading=heading)], allow_sliding=True)
    plain.reset(), slide.reset()
    _, a, _, _ = run(plain, [F])
    _, b, _, _ = run(slide, [F])
    assert a["collided"] and b["collided"]  # both moved less than 0.25 m
    assert slide.agent_pose.y > plain.agent_pose.y + 0.05
    assert slide.agent_pose.y == pytest.approx(0.625 + 0.25 * math.sin(heading), abs=1e-9)


def test_twelve_left_turns_return_heading_and_pose_frame(scenes: Path) -> None:
    env = make_env(scenes, [ep("r0", "room.glb", (2.525, 2.525, 0.0), 0.7)])
    obs, _ = env.reset()
    np.testing.assert_allclose(obs["pose"], [0, 0, 0], atol=1e-6)
    thetas = [run(env, [L])[1] and env._observe()["pose"][2] for _ in range(12)]
    assert thetas[2] == pytest.approx(math.pi / 2, abs=1e-5)
    assert thetas[5] == pytest.approx(math.pi, abs=1e-5)  # wrapped to (-pi, pi]
    assert thetas[6] == pytest.approx(-5 * math.pi / 6, abs=1e-5)
    assert thetas[11] == pytest.approx(0.0, abs=1e-5)
    # Two steps ahead, a left turn, one more: (0.5 + 0.25 cos 30, 0.25 sin 30, 30 deg) in the
    # start frame, whatever the world heading (0.7 rad here).
    obs, *_ = env.step(F)
    obs, *_ = env.step(F)
    obs, *_ = env.step(L)
    obs, *_ = env.step(F)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(obs["pose"], [0.5 + 0.25 * c, 0.25 * s, math.radians(30)], atol=1e-5)
    wx = 2.525 + math.cos(0.7) * (0.5 + 0.25 * c) - math.sin(0.7) * 0.25 * s
    assert env.agent_pose.x == pytest.approx(wx)


def test_right_turns_are_clockwise_in_the_pose_frame(scenes: Path) -> None:
    """TURN_RIGHT is its own action: -30 deg (CW) in the start frame, not a left turn."""
    heading = 0.7
    env = make_env(scenes, [ep("r0", "room.glb", (2.525, 2.525, 0.0), heading)])
    env.reset()
    thetas = [run(env, [R])[1] and env._observe()["pose"][2] for _ in range(3)]
    assert thetas[0] == pytest.approx(-math.pi / 6, abs=1e-5)
    assert thetas[2] == pytest.approx(-math.pi / 2, abs=1e-5)
    assert env.agent_pose.theta == pytest.approx(heading - math.pi / 2, abs=1e-9)  # the world heading too
    # A right turn then a step: (0.25 cos 30, -0.25 sin 30) = (0.2165, -0.125) in the start frame.
    env.reset()
    env.step(R)
    obs, *_ = env.step(F)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(obs["pose"], [0.25 * c, -0.25 * s, -math.radians(30)], atol=1e-5)
    world = heading - math.radians(30)  # in the world the step runs along heading 0.7 - 30 deg
    assert env.agent_pose.x == pytest.approx(2.525 + 0.25 * math.cos(world), abs=1e-9)
    assert env.agent_pose.y == pytest.approx(2.525 + 0.25 * math.sin(world), abs=1e-9)


def test_observations_match_spaces_and_sensors(scenes: Path) -> None:
    env = make_env(scenes, [ep("c0")])
    obs, _ = env.reset()
    assert env.observation_space.contains(obs)
    assert obs["rgb"].shape == (24, 32, 3) and obs["depth"].shape == (24, 32, 1)
    # Facing +x down the corridor from x = 0.525: the chair's front face is 4.985 m away.
    centre = obs["depth"][12, 16, 0]
    assert centre == pytest.approx(5.51 - 0.525, abs=0.01)
    assert obs["semantic"][12, 16] == 1 and obs["objectgoal"] == 0  # chair
    assert env.intrinsics.width == 32 and env.intrinsics.hfov_deg == pytest.approx(79.0)
    no_sem = ObjectNavEnv([ep("c0")], scenes, sim_cfg=SimConfig(width=32, height=24, semantic_sensor=False))
    assert "semantic" not in no_sem.observation_space.spaces


def test_episode_selection_and_gymnasium_checks(scenes: Path) -> None:
    eps = [ep("c0"), ep("r0", "room.glb", (0.525, 0.525, 0.0)), ep("c1", heading=1.0)]
    env = make_env(scenes, eps)
    assert [env.reset()[1]["episode_id"] for _ in range(4)] == ["c0", "r0", "c1", "c0"]
    assert env.reset(options={"episode_id": "c1"})[1]["episode_id"] == "c1"
    assert env.reset(options={"episode_index": 1})[1]["scene_id"] == "room.glb"
    with pytest.raises(KeyError, match="nope"):
        env.reset(options={"episode_id": "nope"})
    shuffled = ObjectNavEnv(eps, scenes, sim_cfg=SIM, shuffle=True)
    def one_pass(seed: int) -> list[str]:
        return [shuffled.reset(seed=seed)[1]["episode_id"]] + [shuffled.reset()[1]["episode_id"] for _ in range(2)]

    first = one_pass(3)
    assert sorted(first) == ["c0", "c1", "r0"] and one_pass(3) == first
    check_env(make_env(scenes, eps), skip_render_check=True)


def test_registered_id_and_bad_start(scenes: Path) -> None:
    import objnav.task  # noqa: F401  (registers the id)

    env = gymnasium.make("objnav/ObjectNav-v0", episodes=[ep("c0")], scenes_dir=scenes, sim_cfg=SIM)
    obs, info = env.reset()
    assert info["episode_id"] == "c0" and obs["rgb"].shape == (24, 32, 3)
    env.close()
    off = make_env(scenes, [ep("bad", start=(0.05, 0.05, 0.0))])
    with pytest.raises(ValueError, match="off the navigable area"):
        off.reset()


def test_vector_env_assigns_houses(scenes: Path) -> None:
    eps = [ep(f"c{i}") for i in range(3)] + [ep(f"r{i}", "room.glb", (0.525, 0.525, 0.0)) for i in range(2)]
    groups = assign_houses(eps, 2)
    assert [{e.scene_id for e in g} for g in groups] == [{"corridor.glb"}, {"room.glb"}]
    split = assign_houses(eps[:3], 2)  # one house, two sub-envs: episodes alternate
    assert [[e.episode_id for e in g] for g in split] == [["c0", "c2"], ["c1"]]
    venv = make_vector_env(eps, 2, scenes_dir=scenes, sim_cfg=SIM, asynchronous=False)
    obs, infos = venv.reset(seed=0)
    assert obs["rgb"].shape == (2, 24, 32, 3)
    obs, rew, term, trunc, infos = venv.step(np.array([F, STOP]))
    assert term.tolist() == [False, True] and rew.shape == (2,)
    venv.close()


def test_async_vector_env_runs_workers(scenes: Path) -> None:
    eps = [ep("c0"), ep("r0", "room.glb", (2.525, 2.525, 0.0))]
    venv = make_vector_env(eps, 2, scenes_dir=scenes, sim_cfg=SIM, asynchronous=True)
    try:
        venv.reset(seed=0)
        for _ in range(2):
            obs, *_ = venv.step(np.array([F, L]))
        np.testing.assert_allclose(obs["pose"], [[0.5, 0.0, 0.0], [0.0, 0.0, math.radians(60)]], atol=1e-5)
    finally:
        venv.close()


def test_failure_split_from_ground_truth_view(scenes: Path) -> None:
    # The corridor's chair is 5 m ahead at the start (beyond SEEN_RANGE_M = 3 m), 2 m ahead
    # after 12 forward steps (x = 3.525), where DTS is 1.0 m (region starts at 4.525).
    sim = SimConfig(width=64, height=48, rgb_noise=0.0)

    def outcome(actions, max_steps):
        env = ObjectNavEnv([ep("c0")], scenes, sim_cfg=sim, task_cfg=TaskConfig(max_episode_steps=max_steps))
        env.reset()
        return run(env, actions)[1]

    far = outcome([F] * 4, 4)  # timeout at x = 1.525: the chair 4 m away, never in view
    assert not far["target_seen"] and far["outcome"] == "timeout_exploring"
    near = outcome([F] * 12, 12)  # timeout 2 m from the chair: seen, not reached
    assert near["target_seen"] and near["outcome"] == "seen_not_reached"
    early = outcome([STOP], 12)  # STOP 3 m from the success region: a false-positive stop
    last = outcome([F] * 3 + [STOP], 4)  # the same kind of STOP as the last of 4 steps: the limit's
    assert last["called_stop"] and not last["target_seen"] and last["outcome"] == "timeout_exploring"
    assert not early["target_seen"] and early["outcome"] == "false_positive_stop"
    short = outcome([F] * 13 + [STOP], 20)  # STOP 0.75 m short of the region: at the target, short of it
    assert short["dts"] == pytest.approx(0.75, abs=0.03) and short["outcome"] == "seen_not_reached"
    done = outcome([F] * 16 + [STOP], 20)
    assert done["outcome"] == "success"
