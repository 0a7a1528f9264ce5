"""Library calls behind ``objnav perception train`` and ``objnav perception report``."""

from __future__ import annotations

import platform
import subprocess
from dataclasses import asdict
from pathlib import Path
from typing import Protocol

import torch

from objnav.devices import require_device
from objnav.embodiment import Embodiment
from objnav.perception.config import PerceptionConfig
from objnav.perception.metrics import ReportMetrics
from objnav.perception.records import TrainingRecord
from objnav.sim.config import SimConfig
from objnav.perception.renders import FrameSet, render_split, with_depth_noise
from objnav.task.dataset import read_manifest
from objnav.task.robot_config import RobotConfig
from objnav.types import CameraIntrinsics

TRAIN_SPLIT, VAL_SPLIT = "train", "val"


class PerceptionSections(Protocol):
    """What training and the report read of a run config (``objnav.train.config.Config``)."""

    profile: str
    embodiment: Embodiment
    sim: SimConfig
    perception: PerceptionConfig
    robot: RobotConfig


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def dataset_tag(root: Path) -> str:
    """Which dataset the frames came from: folder name, format version and generator."""
    manifest = read_manifest(root) or {}
    return f"{root.name} (version {manifest.get('version', '?')})"


def val_frames(cfg: PerceptionSections, root: Path, seed: int, progress: bool) -> FrameSet:
    tcfg = cfg.perception.train
    return render_split(root, VAL_SPLIT, cfg.sim, cfg.embodiment, tcfg, tcfg.val_frames_per_house, seed, with_instance=True,
                        progress=progress)


def train(cfg: PerceptionSections, out: Path, root: Path, seed: int, progress: bool = True) -> TrainingRecord:
    """Render the train (and val) houses and train the segmenter into ``out``."""
    from objnav.perception.training import train_segmenter

    tcfg = cfg.perception.train
    require_device("perception.train.device", tcfg.device)  # before an hour of rendering
    torch.set_num_threads(tcfg.threads)
    train_set = render_split(root, TRAIN_SPLIT, cfg.sim, cfg.embodiment, tcfg, tcfg.frames_per_house, seed, progress=progress)
    val_set = val_frames(cfg, root, seed, progress)
    record = TrainingRecord(profile=cfg.profile, dataset=dataset_tag(root),
                            resolution=f"{cfg.sim.width}x{cfg.sim.height}",
                            sim=asdict(cfg.sim), embodiment=asdict(cfg.embodiment), commit=_git_commit(),
                            command=f"objnav perception train --out {out} --profile {cfg.profile} --seed {seed}")
    return train_segmenter(train_set, val_set, tcfg, out, seed, record, progress=progress)


def report(cfg: PerceptionSections, weights: Path, out: Path, root: Path, seed: int, command: str, min_score: float,
           progress: bool = True) -> ReportMetrics:
    """Evaluate ``weights`` on val renders and write the report files into ``out``.

    ``min_score``: a pixel counts as a category from this score up (the mapper's
    ``mapping.category_min_score``, what an agent maps). With ``robot.depth`` enabled the
    segmenter's depth input is the noisy sensor's (labels and distances stay the true ones)."""
    from objnav.perception.evaluation import evaluate, ms_per_frame
    from objnav.perception.learned import LearnedSegmenter
    from objnav.perception.report import frames_picture, write_report
    from objnav.perception.training import plot_curve

    segmenter = LearnedSegmenter.from_file(weights)
    rec = segmenter.record
    frames = val_frames(cfg, root, seed, progress)
    depth_noise = cfg.robot.depth if cfg.robot.depth.enabled else None
    if depth_noise is not None:  # the segmenter sees what the robot's depth sensor gives
        frames = with_depth_noise(frames, depth_noise, (cfg.sim.depth_min_m, cfg.sim.depth_max_m), seed)
    intrinsics = CameraIntrinsics.from_hfov(cfg.sim.width, cfg.sim.height, cfg.sim.hfov_deg)
    torch.set_num_threads(1)
    metrics = ReportMetrics(
        evaluation=evaluate(segmenter, frames, intrinsics, min_score),
        weights=str(weights), dataset=dataset_tag(root), val_houses=len(frames.houses),
        train_houses=len(rec.houses or ()), train_frames=rec.frames,
        epochs=len(rec.history or ()), resolution=f"{cfg.sim.width}x{cfg.sim.height}",
        ms_per_frame=ms_per_frame(segmenter, frames, intrinsics), trained_on=rec.dataset,
        host=platform.node(), commit=_git_commit(),
        seed=seed, in_depth=segmenter.arch.in_depth, depth_noise=depth_noise,
    )
    out.mkdir(parents=True, exist_ok=True)
    frames_picture(segmenter, frames, intrinsics, min_score, out / "frames.png")
    if rec.history:
        plot_curve(rec.history, out / "val_loss.png")
    write_report(out, metrics, command)
    return metrics
