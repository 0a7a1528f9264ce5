"""Episode videos: per step RGB | depth | map, written as GIF (or MP4 with imageio-ffmpeg).

The map panel shows what the agent believes when it says so (``agent.debug_state()``, a
:class:`~objnav.agents.base.MapDebugState`: obstacles, explored area, categories, its trajectory, long-term goal
and target cells); an agent without maps gets the ground-truth top-down plan with its true
trajectory, the target's success region tinted and its objects ringed, so any agent's
video can be read. Frames are composed at the sensor's resolution (reduced to at most
:data:`MAX_PANEL_HEIGHT`; a 500-step GIF at 160x120 is a few MB) and kept as 256-colour
images (1 byte per pixel, fast octree palette) until the episode ends; MP4 frames are
streamed to ffmpeg as they come. Every
:data:`STILL_STRIDE` steps an exact-colour copy is kept as well, so the still for docs (the
kept frame nearest the middle, enlarged to about :data:`STILL_MIN_HEIGHT` pixels) has no
palette banding.
"""

from __future__ import annotations

import importlib.util
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from objnav.eval.drawing import colorize_depth, depth_lut, resize_nearest
from objnav.eval.plan import EvalError, video_file_stem
from objnav.fileio import FILE_MODE, atomic_path, temp_file
from objnav.eval.video_maps import AgentMapPanel, PlanPanel
from objnav.types import Action

VIDEO_FORMATS = ("gif", "mp4")
VIDEO_FPS = 10
MAX_PANEL_HEIGHT = 240  # larger sensors are reduced by an integer factor (paper 640x480 -> 320x240)
STILL_MIN_HEIGHT = 240  # the still is enlarged by an integer factor to at least this panel height
STILL_STRIDE = 10  # keep an exact-colour frame every this many steps for the still
CAPTION_HEIGHT = 14
CAPTION_COLOR = (255, 255, 255)
CAPTION_BACKGROUND = (30, 30, 30)
PALETTE_COLORS = 256
STILL_SUFFIX = ".png"
TOPDOWN_SUFFIX = "_topdown.png"  # the whole trajectory on the house's ground-truth plan
TOPDOWN_PX = 480
ACTION_NAMES = {Action.STOP: "STOP", Action.MOVE_FORWARD: "FORWARD", Action.TURN_LEFT: "LEFT",
                Action.TURN_RIGHT: "RIGHT"}


def check_video_format(fmt: str) -> None:
    """Refuse an unknown format, or MP4 when its encoder is not installed (before any work)."""
    if fmt not in VIDEO_FORMATS:
        raise EvalError(f"unknown video format '{fmt}' (choose one of {', '.join(VIDEO_FORMATS)})")
    if fmt == "mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise EvalError("video format 'mp4' needs the imageio-ffmpeg package "
                        "(pip install imageio-ffmpeg), or use --video-format gif")


class EpisodeRecorder:
    """Collects one frame per observation of an episode and writes the video at the end."""

    def __init__(self, env: Any, out_dir: Path, fmt: str = "gif") -> None:
        check_video_format(fmt)
        ep = env.current_episode
        self.env, self.fmt = env, fmt
        self.episode = ep
        self.out_dir = Path(out_dir)
        self.stem = video_file_stem(ep.episode_id)
        sim = env.sim_cfg
        self.depth_range = (sim.depth_min_m, sim.depth_max_m)
        factor = max(1, math.ceil(sim.height / MAX_PANEL_HEIGHT))
        self.panel_h, self.panel_w = sim.height // factor, sim.width // factor
        self.lut = depth_lut()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.video_path = self.out_dir / f"{self.stem}.{fmt}"
        self.sink: GifSink | Mp4Sink = GifSink() if fmt == "gif" else Mp4Sink(self.video_path)
        self.count = 0
        self.exact: dict[int, np.ndarray] = {}  # frame index -> RGB, every STILL_STRIDE frames
        self.trajectory: list[tuple[float, float]] = []
        self.last_pose = np.zeros(3)
        self._plan: PlanPanel | None = None
        self._agent_map = AgentMapPanel(self.panel_h)

    def add(self, obs: dict[str, Any], info: dict[str, Any], agent: Any, action: Action | None) -> None:
        """Record the frame of one observation (after reset: ``action`` None)."""
        pose = np.asarray(info["agent_position"], dtype=np.float64)
        self.trajectory.append((float(pose[0]), float(pose[1])))
        self.last_pose = pose
        rgb = resize_nearest(np.asarray(obs["rgb"]), self.panel_h, self.panel_w)
        depth = colorize_depth(resize_nearest(obs["depth"][..., 0], self.panel_h, self.panel_w),
                               *self.depth_range, self.lut)
        state = agent.debug_state()
        if state is not None:
            panel = self._agent_map.render(state)
        else:
            panel = self._plan_panel().render(np.array(self.trajectory), pose)
        body = np.concatenate([rgb, depth, panel], axis=1)
        frame = np.empty((CAPTION_HEIGHT + body.shape[0], body.shape[1], 3), dtype=np.uint8)
        frame[:CAPTION_HEIGHT] = CAPTION_BACKGROUND
        frame[CAPTION_HEIGHT:] = body
        image = Image.fromarray(frame)
        ImageDraw.Draw(image).text((3, 1), self._caption(info, action), fill=CAPTION_COLOR)
        index = self.count
        self.count += 1
        self.sink.add(image)
        if index % STILL_STRIDE == 0:
            self.exact[index] = np.asarray(image)
            # A kept frame far before the middle can no longer be the one nearest to it.
            for old in [i for i in self.exact if i < (index + 1) // 2 - STILL_STRIDE]:
                del self.exact[old]

    def _caption(self, info: dict[str, Any], action: Action | None) -> str:
        what = ACTION_NAMES[action] if action is not None else "start"
        return (f"{self.episode.episode_id} {self.episode.object_category} step {int(info['steps'])}"
                f" {what} d={float(info['distance_to_goal']):.2f}m"
                + ("  SUCCESS" if info.get("success") and action is not None and self._over(info) else ""))

    def _over(self, info: dict[str, Any]) -> bool:
        return bool(info.get("called_stop")) or int(info["steps"]) >= self.env.task_cfg.max_episode_steps

    def _plan_panel(self) -> PlanPanel:
        if self._plan is None:
            house = self.env.houses.get(self.episode.scene_id)
            self._plan = PlanPanel(house, self.episode, self.panel_h)
        return self._plan

    def close(self) -> tuple[Path, Path, Path]:
        """Write the video, the still (the kept frame nearest the middle) and the top-down
        trajectory picture; returns their paths."""
        if not self.count:
            raise RuntimeError("no frames recorded")
        self.sink.finish(self.video_path)
        still = self.out_dir / f"{self.stem}{STILL_SUFFIX}"
        mid = self.count // 2
        nearest = min(self.exact, key=lambda i: (abs(i - mid), i))
        scale = max(1, math.ceil(STILL_MIN_HEIGHT / self.panel_h))
        image = Image.fromarray(self.exact[nearest])
        image = image.resize((image.width * scale, image.height * scale), Image.Resampling.NEAREST)
        with atomic_path(still) as tmp:
            image.save(tmp, format="PNG")
        self.exact = {}
        topdown = self.out_dir / f"{self.stem}{TOPDOWN_SUFFIX}"
        plan = PlanPanel(self.env.houses.get(self.episode.scene_id), self.episode, TOPDOWN_PX)
        with atomic_path(topdown) as tmp:
            Image.fromarray(plan.render(np.array(self.trajectory), self.last_pose)).save(tmp, format="PNG")
        return self.video_path, still, topdown

    def abort(self) -> None:
        """Drop a video whose episode failed (no partial file is left behind)."""
        self.sink.abort()


class GifSink:
    """Frames as 256-colour images (fast octree, no dithering), written as one GIF at the end."""

    def __init__(self) -> None:
        self.frames: list[Image.Image] = []

    def add(self, image: Image.Image) -> None:
        self.frames.append(image.quantize(PALETTE_COLORS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))

    def finish(self, path: Path) -> None:
        first, *rest = self.frames
        # Consecutive frames differ at least in the caption's step number, so none is merged.
        with atomic_path(path) as tmp:
            first.save(tmp, format="GIF", save_all=True, append_images=rest,
                       duration=int(round(1000 / VIDEO_FPS)), loop=0)
        self.frames = []

    def abort(self) -> None:
        self.frames = []


class Mp4Sink:
    """Exact frames streamed to ffmpeg (imageio-ffmpeg) into a temporary file, renamed at the end."""

    def __init__(self, path: Path) -> None:
        import imageio.v2 as imageio

        fd, tmp = temp_file(path)
        os.close(fd)
        self.tmp = Path(tmp)
        self.writer = imageio.get_writer(self.tmp, format="FFMPEG", fps=VIDEO_FPS, macro_block_size=1)

    def add(self, image: Image.Image) -> None:
        self.writer.append_data(_even(np.asarray(image)))

    def finish(self, path: Path) -> None:
        self.writer.close()
        os.chmod(self.tmp, FILE_MODE)
        os.replace(self.tmp, path)

    def abort(self) -> None:
        self.writer.close()
        self.tmp.unlink(missing_ok=True)


def _even(frame: np.ndarray) -> np.ndarray:
    """H.264 with yuv420p needs even sides: drop a last row/column if odd."""
    h, w = frame.shape[:2]
    return frame[: h - h % 2, : w - w % 2]
