"""``ObjectNavEnv``: the ObjectNav task as a gymnasium environment on the built-in simulator.

Observation (a ``Dict`` space):

- ``rgb``: (H, W, 3) uint8; ``depth``: (H, W, 1) float32 metric z-depth clipped to
  [depth_min, depth_max] (the far limit also means "no return"; with ``robot.depth`` noise
  it is the noisy reading); ``semantic``: (H, W) uint8
  ground-truth category ids (:mod:`objnav.sim.categories`), only when
  ``sim_cfg.semantic_sensor``;
- ``pose``: (3,) float32 (x, y, theta) relative to the episode start: the start is the
  origin facing +x, y to the agent's left at the start, theta counter-clockwise in radians,
  wrapped to (-pi, pi]. With ``robot.pose`` noise it is the odometry estimate, which drifts;
- ``objectgoal``: Discrete(6), the index into ``GOAL_CATEGORIES``.

The camera intrinsics are :attr:`ObjectNavEnv.intrinsics`, the camera mount
:attr:`ObjectNavEnv.camera`. Actions are :class:`objnav.types.Action` (Discrete(4)).

Reward: the decrease of the geodesic distance to the success region during the step, in
metres (positive when approaching, 0 for turns); training code scales or aggregates it.
An episode *terminates* on STOP and is *truncated* after ``max_episode_steps``. ``info``
carries the metrics of :class:`objnav.task.metrics.EpisodeMetrics` at every step ("if the
episode ended now"), final at the end, plus the episode's identity and ``collided``;
:meth:`ObjectNavEnv.episode_result` gives the same as a typed
:class:`objnav.task.metrics.EpisodeResult`, which evaluation and training read.

The robot (``robot_cfg``, :mod:`objnav.task.noise`): actuation noise changes where the agent
really goes (still clipped by the navigable area), depth noise what it sees, pose noise
what it believes; collisions, rewards and metrics always use the true pose. Each episode's
noise comes from its own generators, seeded from the episode and the reset seed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from objnav.embodiment import Embodiment
from objnav.sim.categories import CATEGORIES, NUM_GOALS, goal_semantic_id
from objnav.sim.config import SimConfig
from objnav.task.config import TaskConfig
from objnav.task.episodes import Episode, EpisodeFileError, load_episodes
from objnav.sim.scene_source import DEFAULT_SETTINGS, SceneSettings
from objnav.task.habitat_episodes import INSTANCES, episode_region, region_kind
from objnav.task.houses import House, HouseCache
from objnav.task.metrics import EpisodeMetrics, EpisodeResult, target_in_view
from objnav.task.motion import SEGMENT_SAMPLE_FRACTION, Pose2D, body_delta, move, wrap_angle
from objnav.task.noise import ActuationNoise, DepthNoise, NoiseStreams, PoseSensor, episode_streams
from objnav.task.registration import ENV_ID  # noqa: F401  (re-exported)
from objnav.task.robot_config import RobotConfig
from objnav.types import Action, CameraIntrinsics, CameraPose

RENDER_FPS = 10
# Bound of the pose observation's x, y (m): far beyond any house, finite for space checks.
POSE_LIMIT_M = 1000.0
VIEW_REGION_CACHE = 16  # view-point success regions kept (one per scene and goal category)


class ObjectNavEnv(gymnasium.Env):
    """ObjectNav episodes of one or more houses (see the module docstring for the spaces).

    ``episodes`` is a list of :class:`Episode` or an episode file; ``scenes_dir`` the folder
    that episode ``scene_id`` s are relative to. Without ``episodes``, the ``split`` of the
    default dataset under ``root`` is used (built first if missing). ``reset(options=
    {"episode_index": i})`` or ``{"episode_id": ...}`` picks an episode (paired evaluation);
    otherwise episodes run in order, or reshuffled every pass when ``shuffle``; a ``seed``
    restarts that sequence (so ``reset(seed=s)`` is reproducible); ``robot_cfg`` the robot's
    noise (default: none).

    ``scene_settings`` says how the scenes folder's files are read (up axis, category map);
    ``success_region`` whether success is near the labelled instances (``instances``, the
    default), near the goals' Habitat view points (``view_points``) or the latter where
    present (``auto``), see :mod:`objnav.task.habitat_episodes`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        episodes: Sequence[Episode] | str | Path | None = None,
        scenes_dir: str | Path | None = None,
        *,
        split: str = "val",
        root: str | Path | None = None,
        sim_cfg: SimConfig | None = None,
        task_cfg: TaskConfig | None = None,
        body: Embodiment | None = None,
        robot_cfg: RobotConfig | None = None,
        shuffle: bool = False,
        render_mode: str | None = None,
        max_cached_houses: int = 8,
        scene_settings: SceneSettings = DEFAULT_SETTINGS,
        success_region: str = INSTANCES,
    ) -> None:
        self.sim_cfg = sim_cfg or SimConfig()
        self.task_cfg = task_cfg or TaskConfig()
        self.body = body or Embodiment()
        self.robot_cfg = robot_cfg or RobotConfig()
        self.sim_cfg.validate()
        self.task_cfg.validate()
        self.body.validate()
        self.robot_cfg.validate()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.episodes, scenes = _resolve_episodes(episodes, scenes_dir, split, root)
        if not self.episodes:
            raise ValueError("ObjectNavEnv needs at least one episode")
        self._index_of_id: dict[str, list[int]] = {}
        for i, ep in enumerate(self.episodes):
            self._index_of_id.setdefault(ep.episode_id, []).append(i)
        self.houses = HouseCache(scenes, self.sim_cfg, self.body, max_cached_houses, scene_settings=scene_settings)
        for ep in self.episodes:
            region_kind(ep, success_region)  # a bad setting fails here, not mid-run
        self.success_region = success_region
        self._view_regions: dict[tuple[str, str], Any] = {}
        self.shuffle = shuffle
        self.intrinsics = CameraIntrinsics.from_hfov(self.sim_cfg.width, self.sim_cfg.height, self.sim_cfg.hfov_deg)
        self.camera = CameraPose(self.body.camera_height_m, self.sim_cfg.camera_tilt_deg)
        self.action_space = spaces.Discrete(len(Action))
        self.observation_space = self._make_observation_space()
        self._order: list[int] = []
        self._cursor = 0
        self._episode: Episode | None = None
        self._house: House | None = None
        self._region = None
        self._last_rgb: np.ndarray | None = None
        robot = self.robot_cfg
        self._actuation = ActuationNoise(robot.actuation) if robot.actuation.enabled else None
        depth_range = (self.sim_cfg.depth_min_m, self.sim_cfg.depth_max_m)
        self._depth_noise = DepthNoise(robot.depth, depth_range) if robot.depth.enabled else None
        self._pose_sensor = PoseSensor(robot.pose)
        self._noise_seed, self._unseeded_resets = 0, 0
        self._streams: NoiseStreams | None = None

    def _make_observation_space(self) -> spaces.Dict:
        h, w = self.sim_cfg.height, self.sim_cfg.width
        pose_hi = np.array([POSE_LIMIT_M, POSE_LIMIT_M, math.pi], dtype=np.float32)
        obs = {
            "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
            "depth": spaces.Box(0.0, self.sim_cfg.depth_max_m, (h, w, 1), np.float32),
            "pose": spaces.Box(-pose_hi, pose_hi, (3,), np.float32),
            "objectgoal": spaces.Discrete(NUM_GOALS),
        }
        if self.sim_cfg.semantic_sensor:
            obs["semantic"] = spaces.Box(0, len(CATEGORIES) - 1, (h, w), np.uint8)
        return spaces.Dict(obs)

    # -- episode selection ----------------------------------------------------------------

    def _next_index(self) -> int:
        if self._cursor >= len(self._order):
            n = len(self.episodes)
            self._order = [int(i) for i in self.np_random.permutation(n)] if self.shuffle else list(range(n))
            self._cursor = 0
        i = self._order[self._cursor]
        self._cursor += 1
        return i

    def _pick(self, options: dict[str, Any] | None) -> int:
        options = options or {}
        unknown = set(options) - {"episode_index", "episode_id"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; use episode_index or episode_id")
        if "episode_id" in options:
            eid = str(options["episode_id"])
            found = self._index_of_id.get(eid, [])
            if not found:
                raise KeyError(f"no episode with id '{eid}' among {len(self.episodes)} episodes")
            if len(found) > 1:
                raise KeyError(f"episode id '{eid}' is used by {len(found)} episodes (several scenes); "
                               "use episode_index")
            return found[0]
        if "episode_index" in options:
            i = int(options["episode_index"])
            if not 0 <= i < len(self.episodes):
                raise IndexError(f"episode_index {i} out of range 0..{len(self.episodes) - 1}")
            return i
        return self._next_index()

    # -- gymnasium API ------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._cursor = len(self._order)  # seeding restarts the episode sequence
            self._noise_seed, self._unseeded_resets = int(seed), 0
        else:
            self._unseeded_resets += 1
        ep = self.episodes[self._pick(options)]
        house = self.houses.get(ep.scene_id)
        region = self._region_of(house, ep)
        if region is None:
            raise EpisodeFileError(f"episode '{ep.episode_id}' of '{ep.scene_id}': field 'object_category': the "
                                   f"house has no reachable {ep.object_category}", field="object_category")
        x, y = ep.start_position[0], ep.start_position[1]
        if not house.navgrid.is_navigable(np.array([x, y])):
            raise EpisodeFileError(f"episode '{ep.episode_id}' of '{ep.scene_id}': field 'start_position' "
                                   f"{[round(v, 3) for v in ep.start_position]} is off the navigable area (inside "
                                   "a wall or furniture, or outside the house)", field="start_position")
        self._episode, self._house, self._region = ep, house, region
        self._start = Pose2D(x, y, ep.start_heading)
        self._pose = Pose2D(x, y, ep.start_heading)
        self._streams = episode_streams(self.robot_cfg.seed, ep.scene_id, ep.episode_id,
                                        self._noise_seed, self._unseeded_resets)
        self._pose_sensor.reset()
        distance = region.distance(x, y)
        if not math.isfinite(distance):
            raise EpisodeFileError(f"episode '{ep.episode_id}' of '{ep.scene_id}': field 'start_position': the "
                                   f"start is not connected to any {ep.object_category}", field="start_position")
        self._metrics = EpisodeMetrics(start_distance_m=distance, protocol=self.task_cfg.success_protocol,
                                       max_steps=self.task_cfg.max_episode_steps)
        self._goal_semantic_id = goal_semantic_id(ep.goal_index)
        return self._observe(), self._info(collided=False)

    def _region_of(self, house: House, ep: Episode) -> Any:
        if region_kind(ep, self.success_region) == INSTANCES:
            return house.goals.region(ep.object_category)
        key = (ep.scene_id, ep.goals_key)
        if key not in self._view_regions:
            if len(self._view_regions) >= VIEW_REGION_CACHE:
                self._view_regions.clear()
            self._view_regions[key] = episode_region(house, ep, self.success_region)
        return self._view_regions[key]

    def step(self, action):
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        if self._metrics.done:
            raise RuntimeError("episode is over; call reset()")
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r}; expected 0..{len(Action) - 1} (objnav.types.Action)")
        action = Action(int(action))
        before = Pose2D(self._pose.x, self._pose.y, self._pose.theta)
        collided = self._act(action)
        after = self._pose
        self._pose_sensor.update(action, body_delta(before, after), self._streams.pose)
        moved = math.hypot(after.x - before.x, after.y - before.y)
        prev = self._metrics.distance_to_goal_m
        dist = self._region.distance(after.x, after.y)
        self._metrics.step(action, moved, collided, dist)
        terminated = action == Action.STOP
        truncated = not terminated and self._metrics.steps >= self.task_cfg.max_episode_steps
        if truncated:
            self._metrics.end()
        return self._observe(), float(prev - dist), terminated, truncated, self._info(collided)

    def _act(self, action: Action) -> bool:
        """Execute ``action`` on the true pose; returns whether the move was blocked."""
        if action == Action.STOP:
            return False
        forward = action == Action.MOVE_FORWARD
        turn = 0.0 if forward else math.radians(self.body.turn_angle_deg)
        turn = -turn if action == Action.TURN_RIGHT else turn
        step = self.body.forward_step_m if forward else 0.0
        delta = (step, 0.0, turn)
        if self._actuation is not None:
            delta = self._actuation.executed(step, turn, self._streams.actuation)
        p = self._pose
        c, s = math.cos(p.theta), math.sin(p.theta)
        dx, dy = c * delta[0] - s * delta[1], s * delta[0] + c * delta[1]
        grid = self._house.navgrid
        x, y, collided = move(p.x, p.y, dx, dy, grid.is_navigable, grid.cell_m * SEGMENT_SAMPLE_FRACTION,
                              self.task_cfg.allow_sliding)
        self._pose = Pose2D(x, y, wrap_angle(p.theta + delta[2]))
        return collided and forward

    def _observe(self) -> dict[str, Any]:
        p = self._pose
        frame = self._house.renderer.render(p.x, p.y, p.theta, self.camera.height_m, self.camera.tilt_deg)
        pose = self._pose_sensor.estimate if self._pose_sensor.active else p.to_frame(self._start)
        depth = frame.depth
        if self._depth_noise is not None:
            depth = self._depth_noise.apply(depth, self._streams.depth)
        obs = {
            "rgb": frame.rgb,
            "depth": depth[..., None],
            "pose": np.asarray(pose, dtype=np.float32),
            "objectgoal": self._episode.goal_index,
        }
        if self.sim_cfg.semantic_sensor:
            obs["semantic"] = frame.semantic
        if not self._metrics.target_seen:  # ground truth, for the failure split only
            self._metrics.target_seen = target_in_view(frame.semantic, frame.depth, self._goal_semantic_id)
        self._last_rgb = frame.rgb
        return obs

    def _info(self, collided: bool) -> dict[str, Any]:
        ep = self._episode
        info: dict[str, Any] = self._metrics.as_dict()
        info.update(
            episode_id=ep.episode_id,
            scene_id=ep.scene_id,
            object_category=ep.object_category,
            collided=bool(collided),
            agent_position=np.array([self._pose.x, self._pose.y, self._pose.theta]),
        )
        return info

    def episode_result(self) -> EpisodeResult:
        """The current episode's identity and metrics so far (final once it has ended)."""
        if self._episode is None:
            raise RuntimeError("no episode yet: call reset() first")
        ep = self._episode
        return EpisodeResult.of(self._metrics, ep.episode_id, ep.scene_id, ep.object_category)

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return self._last_rgb
        return None

    @property
    def agent_pose(self) -> Pose2D:
        """The true world pose (x, y, heading) -- for oracles, debugging and tests."""
        return self._pose

    @property
    def current_episode(self) -> Episode | None:
        return self._episode

    @property
    def current_region(self) -> Any:
        """The current episode's success region (:class:`objnav.task.goals.GoalRegion`), after reset."""
        return self._region


def _resolve_episodes(
    episodes: Sequence[Episode] | str | Path | None,
    scenes_dir: str | Path | None,
    split: str,
    root: str | Path | None,
) -> tuple[list[Episode], Path]:
    """Episodes and their scenes folder from a list, a file, or the default dataset's split."""
    if episodes is None:
        from objnav.task.dataset import DEFAULT_ROOT, ensure_dataset, load_split

        root = Path(root) if root is not None else DEFAULT_ROOT
        ensure_dataset(root, split)
        return load_split(root, split), Path(scenes_dir) if scenes_dir else root / "scenes"
    if isinstance(episodes, (str, Path)):
        path = Path(episodes)
        loaded = load_episodes(path)
        if scenes_dir is None:
            guess = path.resolve().parents[2] / "scenes" if len(path.resolve().parents) > 2 else None
            if guess is None or not guess.is_dir():
                raise ValueError(f"{path}: pass scenes_dir (the folder the episodes' scene_id are relative to)")
            scenes_dir = guess
        return loaded, Path(scenes_dir)
    if scenes_dir is None:
        raise ValueError("pass scenes_dir with an episode list")
    return list(episodes), Path(scenes_dir)
