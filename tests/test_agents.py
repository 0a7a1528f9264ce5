"""The modular agent and the baselines on hand-built rooms at 160x120, judged by the env.

Frames: world (scene, Z up) -> start frame (start at the origin facing +x) -> global map
cells (col = x / 0.05 + 240, row = y / 0.05 + 240). Numbers below are worked out by hand
from the room geometry of :func:`scenes_helpers.make_room_scene` (interior [0, w] x [0, d]).
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.agents.adapters import (
    ObservationAdapter,
    episode_info,
    map_cell_centres_world,
    start_to_world,
    world_to_map_cells,
    world_to_start,
)
from objnav.agents.base import EpisodeInfo, GoalDecision, LongTermGoalPolicy, PolicyContext
from objnav.agents.baselines import RANDOM_ACTIONS, FrontierPolicy, RandomAgent
from objnav.agents.episode import run_episode
from objnav.agents.modular import ModularAgent
from objnav.agents.registry import AgentRegistry, known_agents, make_agent
from objnav.planning.planner import PlanReason
from objnav.train.config import load_config
from objnav.mapping.channels import EXPLORED, OBSTACLE
from objnav.sim.gltf_io import save_scene
from objnav.task.env import ObjectNavEnv
from objnav.task.episodes import Episode
from objnav.types import Action
from scenes_helpers import make_room_scene

# The hand-worked cells below use a 480-cell map (the start at cell (240, 240)), not the default size.
# 160x120, 5 cm map of 480 cells; ground-truth perception: these tests check the agents'
# exploring, planning and stopping on hand-built rooms (the learned segmenter, the
# profiles' default, is tested in test_segmenter_learned.py).
CFG = load_config("cpu", overrides=["mapping.global_cells=480", "perception.kind=gt"])
CELL, HALF = CFG.mapping.cell_m, CFG.mapping.global_cells // 2
CHAIR_H = 0.9


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("agent_scenes")
    # A 6 x 4 room; a wall at x in [3, 3.1] from y = 0 to 3 (a 1 m gap at the top); a chair behind it.
    walled = make_room_scene(6.0, 4.0, inner_walls=[((3.0, 0.0), (3.1, 3.0))],
                             objects=[("chair", (4.5, 0.5, 0.0), (4.9, 0.9, CHAIR_H))], name="walled")
    # Two 4 x 4 rooms joined by a 1 m door at y in [1.5, 2.5]; the chair in the far room.
    rooms = make_room_scene(8.0, 4.0, inner_walls=[((4.0, 0.0), (4.1, 1.5)), ((4.0, 2.5), (4.1, 4.0))],
                            objects=[("chair", (6.5, 3.0, 0.0), (6.9, 3.4, CHAIR_H))], name="rooms")
    # An open 4 x 6 room; a 0.3 m box the camera cannot see from close by (below its view).
    low = make_room_scene(4.0, 6.0, objects=[("cabinet", (2.0, 2.5, 0.0), (2.5, 3.5, 0.3)),
                                             ("chair", (3.4, 5.4, 0.0), (3.8, 5.8, CHAIR_H))], name="low")
    # A tv panel at the back of a 0.6 m deep cabinet against the y = 4 wall: the planner's
    # goal band (its dilation radius, 0.2 m) round the tv never meets the free floor.
    tv = make_room_scene(4.0, 4.0, objects=[("cabinet", (1.5, 3.4, 0.0), (2.5, 4.0, 0.6)),
                                            ("tv", (1.6, 3.92, 0.6), (2.4, 3.98, 1.2))], name="tvcab")
    for scene in (walled, rooms, low, tv):
        save_scene(scene, root / f"{scene.name}.glb")
    return root


def make_env(scenes: Path, scene: str, start: tuple[float, float], heading: float, steps: int = 150,
             category: str = "chair") -> ObjectNavEnv:
    episode = Episode(f"{scene}-0", f"{scene}.glb", (start[0], start[1], 0.0), heading, category, 1.0, 1.0, None)
    task = CFG.task.__class__(max_episode_steps=steps)
    return ObjectNavEnv([episode], scenes, sim_cfg=CFG.sim, task_cfg=task)


class FixedGoalPolicy(LongTermGoalPolicy):
    """Always the same start-frame point (x, y) as the goal, every ``every`` steps."""

    name = "fixed"

    def __init__(self, xy: tuple[float, float], every: int = 25) -> None:
        self.xy, self.every, self.calls = xy, every, 0

    def decide(self, ctx: PolicyContext) -> GoalDecision:
        self.calls += 1
        g = 2 * HALF
        goal = np.zeros((g, g), dtype=bool)
        goal[int(self.xy[1] / CELL + HALF), int(self.xy[0] / CELL + HALF)] = True
        size = ctx.local_maps.shape[-1]
        return GoalDecision(np.zeros((size, size), dtype=bool), global_goal_mask=goal, next_decision_in=self.every)


# ------------------------------------------------------------------ frames
def test_world_to_start_frame_to_map_cells_by_hand() -> None:
    start, heading = (2.0, 1.0), math.pi / 2  # facing world +y
    # World (2, 3) is 2 m straight ahead -> start (2, 0) -> col 240 + 40, row 240.
    assert world_to_start(np.array([2.0, 3.0]), start, heading) == pytest.approx([2.0, 0.0])
    assert world_to_map_cells(np.array([2.0, 3.0]), start, heading, CFG.mapping) == pytest.approx([240.0, 280.0])
    # World (1, 1) is 1 m to the agent's left (-x when facing +y) -> start (0, 1) -> row 260;
    # world (3, 1) to its right -> row 220.
    assert world_to_map_cells(np.array([1.0, 1.0]), start, heading, CFG.mapping) == pytest.approx([260.0, 240.0])
    assert world_to_map_cells(np.array([3.0, 1.0]), start, heading, CFG.mapping) == pytest.approx([220.0, 240.0])
    xy = np.array([[0.3, -4.0], [7.0, 2.5]])
    assert start_to_world(world_to_start(xy, start, 0.7), start, 0.7) == pytest.approx(xy)
    centres = map_cell_centres_world(start, heading, CFG.mapping)
    assert centres[240, 280] == pytest.approx([2.0 - 0.025, 3.025])  # centre of cell (240, 280)


def test_env_pose_is_the_start_frame_and_privileged_maps_by_hand(scenes: Path) -> None:
    env = make_env(scenes, "walled", (1.025, 1.025), math.pi / 2)
    obs, _ = env.reset()
    for action in (Action.MOVE_FORWARD, Action.TURN_RIGHT, Action.MOVE_FORWARD):
        obs, *_ = env.step(int(action))
    p = env.agent_pose
    assert obs["pose"][:2] == pytest.approx(world_to_start(np.array([p.x, p.y]), (1.025, 1.025), math.pi / 2), abs=1e-5)
    priv = episode_info(env, CFG.mapping, privileged=True).privileged
    # Chair centre (4.7, 0.7): start frame (x, y) = (0.7 - 1.025, -(4.7 - 1.025)) -> row 166.5, col 233.5.
    assert priv.target[166, 233] and not priv.target[166, 253]
    # Facing +y, world x is start-frame -y: the wall x in [3, 3.1], y < 3 is a row band of the
    # map. At world y = 2: its faces x = 3.0 and 3.1 -> rows 200.5 and 198.5, col 259.5 (the
    # NavGrid rasterises faces, so the faces' cells 200 and 198 are obstacles); 0.5 m off, free.
    obstacle = priv.obstacle
    assert obstacle[200, 259] and obstacle[198, 259] and obstacle[200, 250]
    assert not obstacle[209, 259] and not obstacle[189, 259]
    assert priv.obstacle[0, 0]  # far outside the house: not floor


# ------------------------------------------------------------------ the agent loop
def test_mapped_walls_match_the_navgrid(scenes: Path) -> None:
    env = make_env(scenes, "low", (1.025, 3.025), math.pi / 2)  # facing the y = 6 wall, 2.975 m ahead
    agent = ModularAgent(FixedGoalPolicy((0.0, 0.0)), CFG.mapping, CFG.planner)
    obs, _ = env.reset()
    agent.reset(episode_info(env, CFG.mapping))
    adapt = ObservationAdapter.from_env(env)
    for action in (Action.TURN_LEFT, Action.TURN_RIGHT, Action.TURN_RIGHT):
        agent.act(adapt(obs))
        obs, *_ = env.step(int(action))
    agent.act(adapt(obs))
    maps = agent.state.maps[0].numpy()
    # The wall face at start-frame x = 2.975 m lies in column 240 + 59 = 299, rows near 240.
    assert maps[OBSTACLE, 236:245, 299].all()
    assert not maps[OBSTACLE, 236:245, 250:297].any() and maps[EXPLORED, 236:245, 270:297].all()
    # Every mapped obstacle cell is an obstacle of the NavGrid (within one cell).
    grid = env.houses.get("low.glb").navgrid
    rows, cols = np.nonzero(maps[OBSTACLE] > 0.5)
    world = map_cell_centres_world((1.025, 3.025), math.pi / 2, CFG.mapping)[rows, cols]
    rc = grid.world_to_cell(world)
    near = np.zeros(len(rc), dtype=bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r, c = np.clip(rc[:, 0] + dr, 0, grid.shape[0] - 1), np.clip(rc[:, 1] + dc, 0, grid.shape[1] - 1)
            near |= grid.obstacle[r, c] | ~grid.floor[r, c]
    assert len(rows) > 100 and near.mean() > 0.99


def test_blocked_move_is_recorded_in_the_collision_map(scenes: Path) -> None:
    grid_env = make_env(scenes, "low", (1.025, 3.025), 0.0)
    grid = grid_env.houses.get("low.glb").navgrid
    # The last navigable cell centre before the 0.3 m box (x >= 2.0) on the row y = 3.025.
    xs = np.arange(1.025, 2.0, CELL)
    nav = grid.is_navigable(np.stack([xs, np.full_like(xs, 3.025)], axis=-1))
    x0 = float(xs[nav][-1])
    env = make_env(scenes, "low", (x0, 3.025), 0.0)
    agent = ModularAgent(FixedGoalPolicy((1.5, 0.0)), CFG.mapping, CFG.planner)  # a goal beyond the box
    obs, _ = env.reset()
    agent.reset(episode_info(env, CFG.mapping))
    adapt = ObservationAdapter.from_env(env)
    assert agent.act(adapt(obs)) == Action.MOVE_FORWARD  # the box is below the camera's view
    obs, _, _, _, info = env.step(int(Action.MOVE_FORWARD))
    assert info["collided"]
    agent.act(adapt(obs))
    assert agent._last_plan.collision
    # The agent moved 1.25 cm (start-frame x = 0.0125, col 240.25). Blocked rectangle: 0.18 to
    # 0.33 m ahead of it (cols 243.85 .. 246.85: cells 244-246), 0.36 m wide (rows 236-243).
    mask = agent.planner.collisions.mask
    assert mask[240, 244:247].all() and mask[236:244, 245].all() and not mask[240, 238:244].any()
    assert not mask[235, 245] and not mask[244, 245] and not mask[240, 247]
    # The agent's own memory of it: one cell just beyond the body's front (col 240.25 + 4.1).
    assert np.argwhere(agent.debug_state().bumped_cells).tolist() == [[240, 244]]


def test_decisions_every_interval_and_local_goal_pasted_at_window_origin(scenes: Path) -> None:
    env = make_env(scenes, "walled", (0.525, 0.525), 0.0)
    every_six = dataclasses.replace(CFG, embodiment=dataclasses.replace(CFG.embodiment, decision_interval=6))
    agent = make_agent("random-goal", every_six, 3)
    obs, _ = env.reset()
    agent.reset(episode_info(env, CFG.mapping))
    adapt = ObservationAdapter.from_env(env)
    for _ in range(14):
        agent.act(adapt(obs))
        dbg = agent.debug_state()
        origin, local = dbg.goal_origin, np.argwhere(dbg.long_term_goal_local)
        assert np.argwhere(dbg.long_term_goal).tolist() == (local + origin).tolist()
        obs, *_ = env.step(int(agent._last_action))
    assert agent.decisions >= 3  # steps 0, 6, 12 (more when a goal was reached early)


def test_fixed_interval_without_reaching(scenes: Path) -> None:
    env = make_env(scenes, "low", (0.525, 0.525), 0.0)
    policy = FixedGoalPolicy((3.0, 5.0), every=7)  # 5.8 m away: not reached in 20 steps
    agent = ModularAgent(policy, CFG.mapping, CFG.planner)
    obs, _ = env.reset()
    agent.reset(episode_info(env, CFG.mapping))
    adapt = ObservationAdapter.from_env(env)
    for _ in range(20):
        obs, *_ = env.step(int(agent.act(adapt(obs))))
    assert policy.calls == 3  # steps 0, 7 and 14


# ------------------------------------------------------------------ the oracle and honest agents
@pytest.mark.parametrize(
    "scene,start,heading",
    [("walled", (1.025, 1.025), 0.0), ("rooms", (1.025, 3.025), 2.0), ("rooms", (2.525, 0.775), -0.6)],
)
def test_oracle_succeeds_around_walls_and_through_doors(scenes: Path, scene: str, start, heading: float) -> None:
    env = make_env(scenes, scene, start, heading)
    agent = make_agent("oracle", CFG, 0)
    info = run_episode(env, agent, CFG.mapping)
    assert info["called_stop"] and info["success"] == 1.0 and info["spl"] > 0.6
    assert agent.debug_state().reason == PlanReason.TARGET_REACHED


def test_oracle_approaches_a_target_walled_off_by_its_cabinet(scenes: Path) -> None:
    env = make_env(scenes, "tvcab", (2.025, 1.025), 0.0, category="tv")
    agent = make_agent("oracle", CFG, 0)
    info = run_episode(env, agent, CFG.mapping)
    assert agent._approach.target is not None  # the tv itself was unreachable
    assert info["called_stop"] and info["success"] == 1.0
    # Stopped within reach of the tv (y = 3.92) but in front of the cabinet (y < 3.4 - 0.18).
    assert 3.92 - 0.9 - 0.05 <= env.agent_pose.y <= 3.4 - 0.18 + 1e-6


def test_frontier_agent_finds_the_chair_behind_the_wall(scenes: Path) -> None:
    env = make_env(scenes, "walled", (1.025, 1.025), math.pi, steps=300)
    info = run_episode(env, make_agent("frontier", CFG, 0), CFG.mapping)
    assert info["called_stop"] and info["success"] == 1.0


def test_oracle_without_privileged_info_is_a_clear_error(scenes: Path) -> None:
    env = make_env(scenes, "walled", (1.025, 1.025), 0.0)
    agent = make_agent("oracle", CFG, 0)
    obs, _ = env.reset()
    agent.reset(EpisodeInfo(goal=0))
    with pytest.raises(ValueError, match="privileged"):
        agent.act(ObservationAdapter.from_env(env)(obs))


# ------------------------------------------------------------------ baselines
def test_random_agent_is_uniform_and_seeded() -> None:
    agent = RandomAgent(5)
    actions = np.array([int(agent.act(None)) for _ in range(8000)])
    freq = np.bincount(actions, minlength=4) / len(actions)
    assert set(RANDOM_ACTIONS) == set(Action)
    assert np.all(np.abs(freq - 0.25) < 0.02)  # 4 sigma of a binomial at n = 8000
    again = RandomAgent(5)
    assert [int(again.act(None)) for _ in range(50)] == actions[:50].tolist()
    assert [int(RandomAgent(6).act(None)) for _ in range(50)] != actions[:50].tolist()


def dijkstra_cells(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """8-connected Dijkstra in cells: an independent check of geodesic nearness."""
    dist = np.full(free.shape, np.inf)
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr or dc) and 0 <= nr < free.shape[0] and 0 <= nc < free.shape[1] and free[nr, nc]:
                    nd = d + math.hypot(dr, dc)
                    if nd < dist[nr, nc]:
                        dist[nr, nc] = nd
                        heapq.heappush(heap, (nd, (nr, nc)))
    return dist


def frontier_context(size: int = 100) -> PolicyContext:
    """An explored box rows/cols 10..89 walled all round, with openings A (left) and B (right)
    at rows 40..60, and an inner wall at cols 30-31 closing A off from the agent at (50, 40)."""
    maps = np.zeros((2 + 6, size, size), dtype=np.float32)
    maps[EXPLORED, 10:90, 10:90] = 1.0
    wall = np.zeros((size, size), dtype=bool)
    wall[10:12, 10:90] = wall[88:90, 10:90] = wall[10:90, 10:12] = wall[10:90, 88:90] = True
    wall[40:61, 10:12] = wall[40:61, 88:90] = False
    wall[12:88, 30:32] = True
    maps[OBSTACLE] = wall
    return PolicyContext(torch.zeros(1, 14, size, size), maps, np.array([50, 40]), 0.0, 0, 0)


def test_frontier_policy_picks_the_geodesically_nearest_frontier() -> None:
    ctx = frontier_context()
    geodesic = FrontierPolicy(metric="geodesic").decide(ctx)
    euclid = FrontierPolicy(metric="euclidean").decide(ctx)
    (gr, gc), = np.argwhere(geodesic.goal_mask)
    (er, ec), = np.argwhere(euclid.goal_mask)
    policy = FrontierPolicy()
    frontier = policy.frontier_cells(ctx.local_maps)
    assert frontier[gr, gc] and frontier[er, ec]
    assert ec == 10 and gc == 89  # A is 30 cells away in a straight line, B 49, but A is walled off
    free = ~policy_dilated(ctx.local_maps[OBSTACLE] > 0.5, policy.radius)
    dist = dijkstra_cells(free, (50, 40))
    best = np.where(frontier, dist, np.inf).min()
    assert dist[gr, gc] <= best * 1.08 + 1.0  # FMM vs 8-connected Dijkstra (<= 8% apart)


def policy_dilated(mask: np.ndarray, radius: int) -> np.ndarray:
    from scipy import ndimage

    dy, dx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    return ndimage.binary_dilation(mask, structure=dy * dy + dx * dx <= radius * radius)


def test_frontier_policy_skips_visited_frontiers_and_falls_back_to_random() -> None:
    ctx = frontier_context()
    ctx.policy_input[0, 3, 45:56, 80:88] = 1.0  # the agent has stood next to B (local past locations)
    decision = FrontierPolicy(metric="euclidean").decide(ctx)
    assert np.argwhere(decision.goal_mask)[0, 1] == 10
    ctx.local_maps[EXPLORED] = 1.0  # nothing left to explore
    policy = FrontierPolicy(seed=1)
    decision = policy.decide(ctx)
    assert decision.goal_mask.sum() == 1 and policy.last_reason.startswith("random")


# ------------------------------------------------------------------ registry
def test_registry_names_errors_and_lazy_factories() -> None:
    assert {"random", "random-goal", "frontier", "oracle"} <= set(known_agents())
    with pytest.raises(ValueError, match="known agents: .*frontier.*oracle"):
        make_agent("drq-typo", CFG, 0)
    with pytest.raises(TypeError, match="checkpoint"):
        make_agent("frontier", CFG, 0, checkpoint="x.pt")
    registry = AgentRegistry()
    registry.register("my-random", "objnav.agents.registry:_random")
    assert isinstance(registry.make("my-random", CFG, 1), RandomAgent)
    registry.register("broken", "objnav.agents.nowhere:make")
    with pytest.raises(ValueError, match="broken.*nowhere"):
        registry.make("broken", CFG, 0)
    assert isinstance(make_agent("frontier", CFG, 0), ModularAgent)
