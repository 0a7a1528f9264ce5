"""``objnav train``: a thin layer over :func:`objnav.train.api.train`.

Mounted in :mod:`objnav.cli` with ``register_train_commands(app)``. ``--resume`` without
``--config`` or overrides continues with the config stored in the run's ``last.pt``
(``--frames`` may extend the budget); with them, they must give the stored config.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from objnav.cli.common import (DATASET_ROOT, EPISODES_HELP, LOCAL_BACKEND, SUCCESS_REGION_AUTO, UP_AXIS_AUTO,
                               BackendOption, CategoryMapOption, ConfigFileOption, OverridesArgument, QuietOption,
                               RayAddressOption, RootOption, ScenesOption, SuccessRegionOption, UpAxisOption,
                               require_positive)
from objnav.cli.scenes_user import check_pair, scene_settings, user_errors

DEFAULT_PROFILE = "cpu"


def _stored_config(out: Path):  # -> Config
    from objnav.checkpoints import read_checkpoint
    from objnav.config import from_dict
    from objnav.train.api import TrainError
    from objnav.train.checkpoint import LAST_CHECKPOINT
    from objnav.train.config import Config

    path = out / LAST_CHECKPOINT
    if not path.exists():  # a folder there is read_checkpoint's error: "a folder, not a checkpoint file"
        raise TrainError(f"nothing to resume: {path} not found (run without --resume to start the run)",
                         file=path)
    return from_dict(Config, read_checkpoint(path).config, source=str(path))


def train_command(
    agent: str = typer.Option(..., "--agent", help="What to train: drq or semexp."),
    out: Path = typer.Option(..., "--out", help="Run folder, e.g. runs/NAME (metrics.csv, last.pt, eval/, curve)."),
    profile: Optional[str] = typer.Option(None, help=f"Config profile: cpu or paper (default {DEFAULT_PROFILE})."),
    config_file: ConfigFileOption = None,
    overrides: OverridesArgument = None,
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its last.pt."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Discard a run already in --out and start again."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Env streams, each a process unless "
                                          "--processes is lower (train.workers; changes the run's numbers)."),
    processes: Optional[int] = typer.Option(None, "--processes", help="Worker processes the streams share "
                                            "(train.processes; 0: one per stream; never changes the numbers)."),
    frames: Optional[int] = typer.Option(None, "--frames", help="Frame budget (train.total_frames)."),
    root: RootOption = DATASET_ROOT,
    no_tensorboard: bool = typer.Option(False, "--no-tensorboard", help="Log to metrics.csv only."),
    quiet: QuietOption = False,
    scenes: ScenesOption = None,
    episodes: Optional[Path] = typer.Option(None, "--episodes", help="Training episodes: " + EPISODES_HELP),
    up_axis: UpAxisOption = UP_AXIS_AUTO,
    category_map: CategoryMapOption = None,
    success_region: SuccessRegionOption = SUCCESS_REGION_AUTO,
    backend: BackendOption = LOCAL_BACKEND,
    ray_address: RayAddressOption = None,
) -> None:
    """Train the DrQ or SemExp long-term-goal policy (resumable; the result is --out/last.pt).

    --scenes/--episodes train on your own scenes instead of the built-in train split."""
    from objnav.config import with_changes
    from objnav.eval.backend import Backend
    from objnav.train.api import train
    from objnav.train.config import load_config

    check_pair(scenes, episodes)
    with user_errors():
        user = {} if episodes is None else {"episodes": episodes, "scenes": scenes, "success_region": success_region,
                                             "scene_settings": scene_settings(up_axis, category_map)}
    where = Backend.parse(backend, ray_address)
    if resume and config_file is None and not overrides and profile is None:
        cfg = _stored_config(out)
    else:
        cfg = load_config(profile or DEFAULT_PROFILE, config_file, overrides or [])
    for key, flag, value in (("workers", "--workers", workers), ("processes", "--processes", processes),
                             ("total_frames", "--frames", frames)):
        if value is not None:  # one at a time: an error names the option that brought it
            cfg = with_changes(cfg, "train", {key: value}, f"{flag} {value}")
    with user_errors():
        result = train(agent, cfg, out, root=root, resume=resume, overwrite=overwrite, progress=not quiet,
                       tensorboard=not no_tensorboard, notice=typer.echo, backend=where, **user)
    rate = result.train_frames_per_s
    typer.echo(f"{agent}: {result.frames} frames, {result.episodes} episodes, {result.decisions} "
               f"decisions, {result.updates} updates in {result.wall_s / 60:.1f} min"
               + (f", {result.paused_s / 60:.1f} of them stopped" if result.paused_s else "")
               + (f" ({rate:.1f} frames/s while training)" if rate else ""))
    typer.echo(f"wrote {result.checkpoint} (the run's result), {out / 'metrics.csv'}"
               + (f", {result.learning_curve}" if result.learning_curve else ""))


def export_command(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Training checkpoint, e.g. runs/NAME/last.pt."),
    out: Path = typer.Option(..., "--out", help="Policy file to write, e.g. models/drq_cpu.pt."),
) -> None:
    """Keep only the acting weights of a checkpoint (for shipping; eval and demo read it)."""
    from objnav.checkpoints import export_policy

    doc = export_policy(checkpoint, out)
    typer.echo(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): the {doc['kind']} policy of {checkpoint} "
               f"at {doc['source']['frames']} frames")


def critic_check_command(
    run: Path = typer.Argument(..., help="DrQ run folder (its last.pt is checked), e.g. runs/experiments/cpu/drq."),
    out: Path = typer.Option(..., "--out", help="Report folder (critic_check.md, .json, .png)."),
    split: str = typer.Option("val", help="Episodes to run: val, or train (the houses it learned on)."),
    episodes_per_scene: int = typer.Option(8, help="Episodes per house, evenly spread over the split's plan."),
    root: RootOption = DATASET_ROOT,
    quiet: QuietOption = False,
) -> None:
    """Do the critic's Q-values track the returns the policy gets? Runs the actor, compares Q with G."""
    from objnav.train.critic_check import run_critic_check

    require_positive(("--episodes-per-scene", episodes_per_scene))
    run_critic_check(run, root=root, split=split, episodes_per_scene=episodes_per_scene, out=out,
                     progress=not quiet, notice=typer.echo)


def register_train_commands(app: typer.Typer) -> None:
    """Add ``train``, ``export`` and ``critic-check`` to the main app."""
    app.command("train")(train_command)
    app.command("export")(export_command)
    app.command("critic-check")(critic_check_command)
