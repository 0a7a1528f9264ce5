"""``objnav perception train`` and ``objnav perception report``: thin layers over
:mod:`objnav.perception.api`."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Optional

import typer

from objnav.cli.common import DATASET_ROOT, ROOT_HELP, ConfigFileOption, fail

perception_app = typer.Typer(help="Train and assess the learned segmenter.", no_args_is_help=True)


def _config(profile: str, config_file: Optional[Path], overrides: Optional[list[str]]):
    from objnav.config import ConfigError
    from objnav.train.config import load_config

    try:
        return load_config(profile, config_file, overrides or [])
    except ConfigError as err:
        fail(str(err))


@perception_app.command("train")
def perception_train(
    out: Path = typer.Option(..., "--out", help="Weights file to write, e.g. models/segmenter_cpu.pt."),
    profile: str = typer.Option("cpu", help="Config profile: cpu or paper (sets the resolution)."),
    seed: int = typer.Option(0, help="Seed of the renders, the initialisation and the batch order."),
    data: Path = typer.Option(DATASET_ROOT, "--data", help=ROOT_HELP),
    config_file: ConfigFileOption = None,
    overrides: Optional[list[str]] = typer.Argument(None, help="section.key=value overrides (perception.train.*)."),
    quiet: bool = typer.Option(False, help="No progress bars."),
) -> None:
    """Train the segmenter on renders of the train houses (resumes an unfinished run of the same settings)."""
    from objnav.perception import api
    from objnav.task.dataset import DatasetError

    cfg = _config(profile, config_file, overrides)
    try:
        record = api.train(cfg, out, data, seed, progress=not quiet)
    except (DatasetError, ValueError) as err:
        fail(str(err))
    last = record.history[-1]
    typer.echo(f"{out}: {last.epoch} epochs, val loss {last.val_loss:.4f}, "
               f"val goal mIoU {last.val_goal_miou:.3f}")


@perception_app.command("report")
def perception_report(
    weights: Path = typer.Option(..., "--weights", help="Weights file of 'objnav perception train'."),
    out: Path = typer.Option(Path("results/perception"), "--out", help="Report folder."),
    profile: str = typer.Option("cpu", help="Config profile: cpu or paper (sets the resolution)."),
    seed: int = typer.Option(0, help="Seed of the val renders."),
    data: Path = typer.Option(DATASET_ROOT, "--data", help=ROOT_HELP),
    config_file: ConfigFileOption = None,
    overrides: Optional[list[str]] = typer.Argument(None, help="section.key=value overrides."),
    quiet: bool = typer.Option(False, help="No progress bars."),
) -> None:
    """Per-category IoU/precision/recall, recall by distance, false positives, speed, pictures."""
    from objnav.perception import api
    from objnav.perception.learned import WeightsError
    from objnav.task.dataset import DatasetError

    cfg = _config(profile, config_file, overrides)
    command = "objnav " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        metrics = api.report(cfg, weights, out, data, seed, command, cfg.mapping.category_min_score,
                             progress=not quiet)
    except (DatasetError, WeightsError) as err:
        fail(str(err))
    for name, c in metrics.evaluation.categories.items():
        typer.echo(f"{name:13s} IoU {c.iou:.3f}  recall<=3m {c.near_recall:.3f}  "
                   f"FP frames {c.fp_frame_share:.3f}  {'pass' if c.passes else 'FAIL'}")
    typer.echo(f"report in {out}/report.md ({metrics.ms_per_frame.cpu_ms:.2f} ms CPU per frame)")
