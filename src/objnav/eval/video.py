"""Episode videos: per step RGB | depth | map, written as GIF (or MP4 with imageio-ffmpeg).

The map panel shows what the agent believes when it says so (``agent.debug_state()``
with ``global_maps``: obstacles, explored area, categories, its trajectory, long-term goal and
target cells); an agent without maps gets the ground-truth top-down plan with its true
trajectory and the target objects ringed at the success distance, so any agent's video
can be read. Frames are kept as 256-colour images (about 1 byte per pixel) until the
episode ends; then the video and a still of the middle frame are written atomically.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from objnav.eval.drawing import colorize_depth, depth_lut, resize_nearest
from objnav.eval.plan import EvalError, video_file_stem
from objnav.eval.results import FILE_MODE
from objnav.eval.video_maps import AgentMapPanel, PlanPanel
from objnav.types import Action

VIDEO_FORMATS = ("gif", "mp4")
VIDEO_FPS = 10
PANEL_HEIGHT = 240  # every panel is scaled to this height (cpu 160x120 x2, paper 640x480 /2)
CAPTION_HEIGHT = 16
CAPTION_COLOR = (255, 255, 255)
CAPTION_BACKGROUND = (30, 30, 30)
PALETTE_COLORS = 256
STILL_SUFFIX = ".png"
ACTION_NAMES = {Action.STOP: "STOP", Action.MOVE_FORWARD: "FORWARD", Action.TURN_LEFT: "LEFT",
                Action.TURN_RIGHT: "RIGHT"}


def check_video_format(fmt: str) -> None:
    """Refuse an unknown format, or MP4 when its encoder is not installed (before any work)."""
    if fmt not in VIDEO_FORMATS:
        raise EvalError(f"unknown video format '{fmt}' (choose one of {', '.join(VIDEO_FORMATS)})")
    if fmt == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as err:
            raise EvalError("video format 'mp4' needs the imageio-ffmpeg package "
                            "(pip install imageio-ffmpeg), or use --video-format gif") from err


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
        self.panel_w = int(round(sim.width * PANEL_HEIGHT / sim.height))
        self.map_size = PANEL_HEIGHT
        self.lut = depth_lut()
        self.frames: list[Image.Image] = []
        self.trajectory: list[tuple[float, float]] = []
        self._plan: PlanPanel | None = None
        self._agent_map = AgentMapPanel(self.map_size)

    def add(self, obs: dict[str, Any], info: dict[str, Any], agent: Any, action: Action | None) -> None:
        """Record the frame of one observation (after reset: ``action`` None)."""
        pose = np.asarray(info["agent_position"], dtype=np.float64)
        self.trajectory.append((float(pose[0]), float(pose[1])))
        rgb = resize_nearest(np.asarray(obs["rgb"]), PANEL_HEIGHT, self.panel_w)
        depth = colorize_depth(obs["depth"][..., 0], *self.depth_range, self.lut)
        depth = resize_nearest(depth, PANEL_HEIGHT, self.panel_w)
        state = agent.debug_state() or {}
        panel = self._agent_map.render(state) if AgentMapPanel.MAPS_KEY in state else None
        if panel is None:
            panel = self._plan_panel().render(np.array(self.trajectory), pose)
        body = np.concatenate([rgb, depth, panel], axis=1)
        frame = np.empty((CAPTION_HEIGHT + body.shape[0], body.shape[1], 3), dtype=np.uint8)
        frame[:CAPTION_HEIGHT] = CAPTION_BACKGROUND
        frame[CAPTION_HEIGHT:] = body
        image = Image.fromarray(frame)
        ImageDraw.Draw(image).text((4, 2), self._caption(info, action), fill=CAPTION_COLOR)
        self.frames.append(image.quantize(PALETTE_COLORS))

    def _caption(self, info: dict[str, Any], action: Action | None) -> str:
        what = ACTION_NAMES[action] if action is not None else "start"
        return (f"{self.episode.episode_id}  goal: {self.episode.object_category}  step {int(info['steps'])}"
                f"  {what}  distance {float(info['distance_to_goal']):.2f} m"
                + ("  SUCCESS" if info.get("success") and action is not None and self._over(info) else ""))

    def _over(self, info: dict[str, Any]) -> bool:
        return bool(info.get("called_stop")) or int(info["steps"]) >= self.env.task_cfg.max_episode_steps

    def _plan_panel(self) -> PlanPanel:
        if self._plan is None:
            house = self.env.houses.get(self.episode.scene_id)
            self._plan = PlanPanel(house, self.episode, self.map_size)
        return self._plan

    def close(self) -> tuple[Path, Path]:
        """Write the video and the still (middle frame); returns their paths."""
        if not self.frames:
            raise RuntimeError("no frames recorded")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        video = self.out_dir / f"{self.stem}.{self.fmt}"
        still = self.out_dir / f"{self.stem}{STILL_SUFFIX}"
        _atomic(video, self._write_gif if self.fmt == "gif" else self._write_mp4)
        mid = self.frames[len(self.frames) // 2].convert("RGB")
        _atomic(still, lambda p: mid.save(p, format="PNG"))
        self.frames = []
        return video, still

    def _write_gif(self, path: Path) -> None:
        first, *rest = self.frames
        # Consecutive frames differ at least in the caption's step number, so none is merged.
        first.save(path, format="GIF", save_all=True, append_images=rest,
                   duration=int(round(1000 / VIDEO_FPS)), loop=0)

    def _write_mp4(self, path: Path) -> None:
        import imageio.v2 as imageio

        with imageio.get_writer(path, format="FFMPEG", fps=VIDEO_FPS, macro_block_size=1) as writer:
            for frame in self.frames:
                writer.append_data(_even(np.asarray(frame.convert("RGB"))))


def _even(frame: np.ndarray) -> np.ndarray:
    """H.264 with yuv420p needs even sides: drop a last row/column if odd."""
    h, w = frame.shape[:2]
    return frame[: h - h % 2, : w - w % 2]


def _atomic(path: Path, write: Any) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path`` (same suffix), then rename."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise

