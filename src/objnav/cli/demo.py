"""``objnav demo`` (what ``make demo`` runs): agents finding objects in a few minutes.

With the committed DrQ checkpoint it runs a handful of val episodes with the learned agent
and, on the very same episodes, the baselines beside it; without one it says how to train
one and shows the classical agents. It prints a Success / SPL / DTS table and writes an
episode video and a top-down trajectory picture.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Optional

import typer

from objnav.cli.common import (DATASET_ROOT, UP_AXIS_AUTO, CategoryMapOption, EpisodesOption, ScenesOption,
                               UpAxisOption, fail, require_positive)
from objnav.cli.scenes_user import check_pair, scene_settings, user_errors
from objnav.config import ConfigError
from objnav.train.config import load_config

DEMO_CHECKPOINT = Path("models/drq_cpu.pt")
DEMO_OUT = Path("runs/demo")
DEMO_EPISODES_PER_SCENE = 1  # 5 val houses -> 5 episodes
DEMO_BASELINES = ("random", "frontier")
DEMO_WORKERS = 2
TRAIN_HINT = "objnav train --agent drq --profile cpu --out runs/drq"
DEMO_COMMAND = "demo"  # the command word after the program's: what marks an evaluation as the demo's


def run_demo(out: Path, episodes_per_scene: int, checkpoint: Optional[Path], workers: int, root: Path,
             progress: bool = True, user: Optional[dict] = None) -> str:
    """Evaluate the demo's agents on the same val episodes; returns the comparison table.

    ``user``: ``evaluate``'s episodes/scenes/scene_settings arguments for a user's own folder.
    """
    from objnav.eval.harness import evaluate
    from objnav.eval.results import compare_table
    from objnav.perception.factory import check_segmenter

    # The committed policy is Table I's DrQ run (dataset v2, learned perception, the cpu
    # profile's defaults), so every agent runs on the profile as it is.
    cfg = load_config("cpu")
    learned = checkpoint is not None and checkpoint.is_file()
    if checkpoint is not None and not learned and checkpoint != DEMO_CHECKPOINT:
        # only the committed policy may be missing (an install without models/): a path the
        # user named is a typo or a run not trained yet, which eval refuses too
        what = "a folder, not a checkpoint file" if checkpoint.is_dir() else "not found"
        raise FileNotFoundError(f"--checkpoint {checkpoint}: {what} (leave --checkpoint out to show "
                                f"the committed {DEMO_CHECKPOINT})")
    agents = (["drq"] if learned else []) + list(DEMO_BASELINES)
    for name in agents:  # before anything runs: a failed demo leaves every folder as it was
        _check_own_folder(out / name)
    check_segmenter(cfg.perception)  # the learned agents' weights, read before the first episode
    if not learned:
        where = checkpoint or DEMO_CHECKPOINT
        typer.secho(f"No trained DrQ checkpoint at {where}. Train one with\n    {TRAIN_HINT}\n"
                    f"(1 to 3 hours on 2 CPU cores, by the machine) and run `objnav demo --checkpoint runs/drq/last.pt`.\n"
                    f"Showing the classical agents on the same episodes meanwhile.", fg=typer.colors.YELLOW)
    main = agents[0] if learned else "frontier"
    # recorded in each summary; it names the demo even when called from Python (a later demo
    # into the same --out then knows the folders for its own)
    here = shlex.join(sys.argv)
    command = here if sys.argv[1:2] == [DEMO_COMMAND] else f"objnav {DEMO_COMMAND} (called from: {here})"
    paths = []
    for name in agents:
        typer.echo(f"-- {name}")
        evaluate(name, cfg, "val", episodes_per_scene, workers, out / name, root=root,
                 checkpoint=checkpoint if name == "drq" else None, video=1 if name == main else 0,
                 overwrite=True, progress=progress, command=command, **(user or {}))
        paths.append(out / name / "summary.json")
    table = compare_table(paths)
    videos = sorted((out / main / "videos").glob("*"))
    typer.echo("\n" + table + "\n")
    for v in videos:
        typer.echo(f"wrote {v}")
    return table


def _check_own_folder(folder: Path) -> None:
    """Refuse an evaluation folder that holds another command's evaluation: the demo replaces
    only its own earlier runs (its summaries record an ``objnav demo`` command line)."""
    from objnav.eval.summary import load_summary

    summary = folder / "summary.json"
    if not summary.is_file():
        return
    try:  # a summary this objnav cannot read is not the demo's either (EvalError is a ValueError)
        words = shlex.split(load_summary(summary).command or "")
    except (OSError, ValueError):
        words = []
    if words[1:2] != [DEMO_COMMAND]:  # the program, then its command: objnav demo ...
        raise FileExistsError(f"{folder} holds an evaluation that objnav demo did not make ({summary}); "
                              "choose another --out")


def register_demo_command(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        out: Path = typer.Option(DEMO_OUT, help="Output folder (one evaluation folder per agent)."),
        episodes_per_scene: int = typer.Option(DEMO_EPISODES_PER_SCENE, "--episodes-per-scene",
                                               help="Episodes per val house."),
        checkpoint: Optional[Path] = typer.Option(DEMO_CHECKPOINT, help="DrQ checkpoint to show."),
        workers: int = typer.Option(DEMO_WORKERS, help="Worker processes."),
        root: Path = typer.Option(DATASET_ROOT, help="Dataset folder (built when missing)."),
        scenes: ScenesOption = None,
        episodes: EpisodesOption = None,
        up_axis: UpAxisOption = UP_AXIS_AUTO,
        category_map: CategoryMapOption = None,
    ) -> None:
        """Run a handful of val episodes and print Success / SPL / DTS beside the baselines."""
        check_pair(scenes, episodes)
        require_positive(("--episodes-per-scene", episodes_per_scene), ("--workers", workers))
        with user_errors():
            user = None if episodes is None else {"episodes": episodes, "scenes": scenes,
                                                  "scene_settings": scene_settings(up_axis, category_map)}
            try:
                run_demo(out, episodes_per_scene, checkpoint, workers, root, user=user)
            except (ConfigError, ValueError, FileNotFoundError, FileExistsError) as err:
                fail(str(err))
