"""A user's own scenes and episodes on the command line: checks, errors, ``episodes make``.

``objnav eval``, ``demo`` and ``scenes show`` take ``--scenes DIR --episodes FILE_OR_DIR``
(Habitat's layout: one file, or a split file with ``content/``) and the dataset settings
``--up-axis`` and ``--category-map`` (their option types live in :mod:`objnav.cli.common`);
``objnav episodes make --scenes DIR --out FILE`` samples episodes for any folder. Bad files
are one-line errors with exit code 2 (:func:`user_errors`), and warnings (unknown
categories, skipped episodes) one line each.
"""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path
from typing import Iterator, Optional

import typer

from objnav.cli.common import SCENES_HELP, UP_AXIS_AUTO, CategoryMapOption, UpAxisOption, fail
from objnav.errors import UserError

episodes_app = typer.Typer(help="ObjectNav episode files for your own scenes.", no_args_is_help=True)


def _user_error_types() -> tuple[type[BaseException], ...]:
    from objnav.config import ConfigError
    from objnav.eval.plan import EvalError
    from objnav.sim.category_map import CategoryMapError
    from objnav.sim.glb import SceneFileError
    from objnav.sim.scene_frame import FrameError
    from objnav.task.dataset import DatasetError
    from objnav.task.episodes import EpisodeFileError

    return (ConfigError, EvalError, CategoryMapError, SceneFileError, FrameError, DatasetError, EpisodeFileError)


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Bad input -> ``error: <one line>`` and exit 2; warnings -> ``warning: <one line>``."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
        typer.secho(f"warning: {message}", fg=typer.colors.YELLOW, err=True)

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    except _user_error_types() as err:
        # The whole message as one line: a nested reason after a line break (a state dict's
        # mismatching tensor, a YAML position) is the part that says what to fix.
        line = err.line() if isinstance(err, UserError) else " ".join(str(err).split())
        fail(line or type(err).__name__)
    finally:
        warnings.showwarning = old


def scene_settings(up_axis: str, category_map: Optional[str]):  # -> SceneSettings
    """The dataset settings from the options, the category map read now (a bad one fails early)."""
    from objnav.sim.scene_frame import AUTO, UP_AXES
    from objnav.sim.scene_source import SceneSettings

    if up_axis not in (AUTO, *UP_AXES):
        fail(f"--up-axis '{up_axis}': choose auto, y or z")
    settings = SceneSettings(up_axis, category_map or "")
    settings.names()
    return settings


def check_pair(scenes: Optional[Path], episodes: Optional[Path], scenes_alone: bool = False) -> None:
    """``--episodes`` needs ``--scenes``; ``--scenes`` alone only where ``scenes_alone``; both must exist."""
    if scenes is not None and episodes is None and not scenes_alone:
        fail(f"--scenes {scenes} needs --episodes (make some with `objnav episodes make --scenes {scenes} --out FILE`)")
    if episodes is not None and scenes is None:
        fail(f"--episodes {episodes} needs --scenes (the folder its scene_ids are relative to)")
    if episodes is not None and not episodes.exists():
        fail(f"{episodes}: episode file not found")
    if scenes is not None and not scenes.is_dir():
        fail(f"{scenes}: scenes folder not found")


@episodes_app.command("make")
def episodes_make(
    scenes: Path = typer.Option(..., "--scenes", help=SCENES_HELP),
    out: Path = typer.Option(..., "--out", help="Episode file to write (.json.gz or .json), Habitat's format."),
    per_scene: int = typer.Option(50, "--per-scene", help="Episodes per scene."),
    seed: int = typer.Option(0, help="Sampling seed (episodes are a pure function of seed and scene)."),
    up_axis: UpAxisOption = UP_AXIS_AUTO,
    category_map: CategoryMapOption = None,
    profile: str = typer.Option("cpu", help="Config profile giving the agent body and camera."),
) -> None:
    """Sample ObjectNav episodes for every scene in a folder (the built-in rules), in Habitat's format."""
    from objnav.train.config import load_config
    from objnav.task.episode_sampling import make_episodes
    from objnav.task.episodes import episodes_by_scene, save_episodes

    if per_scene < 1:
        fail(f"--per-scene must be >= 1, got {per_scene}")
    check_pair(scenes, None, scenes_alone=True)
    if not out.name.endswith((".json", ".json.gz")):
        fail(f"--out {out}: an episode file ends in .json or .json.gz")
    with user_errors():
        cfg = load_config(profile)
        settings = scene_settings(up_axis, category_map)
        try:
            episodes = make_episodes(scenes, per_scene, seed, cfg.sim, settings, cfg.embodiment)
        except ValueError as err:
            if isinstance(err, _user_error_types()):
                raise
            fail(str(err))
        save_episodes(out, episodes)
    by_scene = episodes_by_scene(episodes)
    typer.echo(f"wrote {out}: {len(episodes)} episodes in {len(by_scene)} scenes")
