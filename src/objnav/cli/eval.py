"""``objnav eval`` and ``objnav compare``: thin layers over :mod:`objnav.eval`.

Mounted in :mod:`objnav.cli` with ``register_eval_commands(app)``.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Optional

import typer

from objnav.cli.common import (DATASET_ROOT, LOCAL_BACKEND, SUCCESS_REGION_AUTO, UP_AXIS_AUTO, BackendOption,
                               CategoryMapOption, ConfigFileOption, EpisodesOption, OverridesArgument, ProfileOption,
                               QuietOption, RayAddressOption, RootOption, ScenesOption, SuccessRegionOption,
                               UpAxisOption, require_positive)
from objnav.cli.scenes_user import check_pair, scene_settings, user_errors


def eval_command(
    agent: str = typer.Option(..., "--agent", help="Agent name: random, random-goal, frontier, oracle, ..."),
    out: Path = typer.Option(..., "--out", help="Output folder (episodes.jsonl, summary.json/.md, videos/)."),
    split: str = typer.Option("val", help="Split to evaluate on: train, val or test."),
    profile: ProfileOption = "cpu",
    config_file: ConfigFileOption = None,
    overrides: OverridesArgument = None,
    episodes_per_scene: Optional[int] = typer.Option(None, "--episodes-per-scene",
                                                     help="First N episodes of each house (default: all)."),
    workers: int = typer.Option(1, help="Worker processes (each starts on its own share of the houses; one that "
                                           "is done takes half of the largest share left)."),
    video: int = typer.Option(0, "--video", help="Record videos of the first K episodes."),
    video_format: str = typer.Option("gif", "--video-format", help="gif, or mp4 (needs imageio-ffmpeg)."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help="Checkpoint of a learned agent."),
    seed: Optional[int] = typer.Option(None, help="Run seed (default: the config's seed)."),
    root: RootOption = DATASET_ROOT,
    overwrite: bool = typer.Option(False, "--overwrite", help="Discard earlier results in --out and start over."),
    quiet: QuietOption = False,
    scenes: ScenesOption = None,
    episodes: EpisodesOption = None,
    up_axis: UpAxisOption = UP_AXIS_AUTO,
    category_map: CategoryMapOption = None,
    success_region: SuccessRegionOption = SUCCESS_REGION_AUTO,
    backend: BackendOption = LOCAL_BACKEND,
    ray_address: RayAddressOption = None,
) -> None:
    """Evaluate an agent on paired episodes (resumable: rerun the same command to continue).

    Episodes come from the built-in dataset (--root, --split) or from your own scenes and
    Habitat episode file (--scenes, --episodes), which are only read."""
    from objnav.eval.backend import Backend
    from objnav.train.config import load_config
    from objnav.eval.harness import evaluate
    from objnav.eval.results import format_stat

    check_pair(scenes, episodes)
    require_positive(("--episodes-per-scene", episodes_per_scene), ("--workers", workers))
    with user_errors():
        user = {} if episodes is None else {"episodes": episodes, "scenes": scenes, "success_region": success_region,
                                             "scene_settings": scene_settings(up_axis, category_map)}
        where = Backend.parse(backend, ray_address)
        cfg = load_config(profile, config_file, overrides or [])
        summary = evaluate(agent, cfg, split, episodes_per_scene, workers, out, root=root, seed=seed,
                           checkpoint=checkpoint, video=video, video_format=video_format, overwrite=overwrite,
                           progress=not quiet, command=shlex.join(["objnav", *sys.argv[1:]]), backend=where,
                           **user)
    typer.echo(f"{agent} on {summary.split}: {summary.episodes} episodes, "
               f"success {format_stat(summary.success)}, SPL {format_stat(summary.spl)}, "
               f"DTS {format_stat(summary.dts)} m")
    if summary.success_region is not None:
        typer.echo(f"success regions: {dict(summary.success_region)}")
    typer.echo(f"wrote {out / 'summary.json'} and {out / 'summary.md'}")


def compare_command(
    summaries: list[Path] = typer.Argument(..., help="summary.json files or evaluation folders."),
    label: Optional[list[str]] = typer.Option(None, "--label", help="Row names, one per summary (default: agent)."),
    allow_unpaired: bool = typer.Option(False, "--allow-unpaired", help="Allow summaries of different episodes."),
    outcomes: bool = typer.Option(False, "--outcomes", help="Add the failure split (false-positive stops, target "
                                  "seen but not reached, timeouts while exploring)."),
    differences: bool = typer.Option(False, "--differences", help="Add the paired per-episode differences, the "
                                     "first summary minus each other one (mean and 95% CI)."),
    categories: bool = typer.Option(False, "--categories", help="Add success per goal category, a column per summary."),
    out: Optional[Path] = typer.Option(None, "--out", help="Also write the tables to this Markdown file (atomically), "
                                       "headed by the command that wrote it, for a document to include."),
) -> None:
    """Print the Markdown table Method | Success | SPL | DTS (means and 95% CIs)."""
    from objnav.eval.results import compare_table
    from objnav.fileio import atomic_write_text

    table = compare_table(summaries, labels=label or None, require_paired=not allow_unpaired, outcomes=outcomes,
                          differences=differences, categories=categories)
    typer.echo(table)
    if out is not None:
        command = shlex.join(["objnav", *sys.argv[1:]])
        atomic_write_text(out, f"Written by `{command}` from the evaluations it names (each summary.json records "
                               f"its own command, commit and machine).\n\n{table}\n")
        typer.echo(f"wrote {out}")


def relabel_command(
    folders: list[Path] = typer.Argument(..., help="Finished evaluation folders (run.json, episodes.jsonl, "
                                         "summary.json)."),
) -> None:
    """Re-derive the failure split of finished evaluations from their episode logs (nothing runs).

    An episode that used every step is a timeout whatever its last action was (the modular
    agents STOP on their last step); logs labelled before that rule are rewritten in place,
    and their summaries recomputed, keeping every other number and noting the relabelling."""
    from objnav.eval.relabel import describe, relabel

    command = shlex.join(["objnav", *sys.argv[1:]])
    for folder in folders:
        typer.echo(describe(relabel(folder, command)))


def register_eval_commands(app: typer.Typer) -> None:
    """Add ``eval``, ``compare`` and ``relabel`` to the main app."""
    app.command("eval")(eval_command)
    app.command("compare")(compare_command)
    app.command("relabel")(relabel_command)
