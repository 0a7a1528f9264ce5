"""Helpers shared by the CLI modules: the one place where errors become a line and a status,
and the options several commands declare alike (one ``Annotated`` type each, so a name,
help text or type is written once; the default stays in each signature, as typer wants).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, NoReturn, Optional

import click
import typer
from typer.core import TyperGroup

from objnav.errors import USER_ERROR_EXIT, UserError, os_error_line
from objnav.eval.backend import BACKEND_HELP, DEFAULT_EVAL_WORKERS, RAY_ADDRESS_HELP, BackendKind
from objnav.sim.scene_frame import AUTO as UP_AXIS_AUTO
from objnav.task.config import AUTO as SUCCESS_REGION_AUTO
from objnav.task.config import DEFAULT_DATASET_ROOT as DATASET_ROOT

ROOT_HELP = "Dataset folder (built there when missing)."
SCENES_HELP = "Folder of your scenes (.glb, HM3D-Semantics); episode scene_ids are relative to it. Only read."
EPISODES_HELP = "Habitat ObjectNav episode file, or a split file/folder with content/ (needs --scenes)."
UP_AXIS_HELP = "Up axis of the scene files: auto (dataset config, asset.extras.up_axis, else the format's), y or z."
CATEGORY_MAP_HELP = "Category map: hm3d, mp3d, or a .yaml/.csv file 'dataset name -> objnav category'."
SUCCESS_REGION_HELP = "Success near Habitat view points where goals have them (auto), always (view_points), or never (instances)."
LOCAL_BACKEND = BackendKind.LOCAL.value

RootOption = Annotated[Path, typer.Option(help=ROOT_HELP)]
ProfileOption = Annotated[str, typer.Option(help="Config profile: cpu or paper.")]
ConfigFileOption = Annotated[Optional[Path], typer.Option("--config", help="YAML file merged over the profile.")]
OverridesArgument = Annotated[Optional[list[str]], typer.Argument(help="section.key=value config overrides.")]
QuietOption = Annotated[bool, typer.Option(help="No progress bar.")]
ScenesOption = Annotated[Optional[Path], typer.Option("--scenes", help=SCENES_HELP)]
EpisodesOption = Annotated[Optional[Path], typer.Option("--episodes", help=EPISODES_HELP)]
UpAxisOption = Annotated[str, typer.Option("--up-axis", help=UP_AXIS_HELP)]
CategoryMapOption = Annotated[Optional[str], typer.Option("--category-map", help=CATEGORY_MAP_HELP)]
SuccessRegionOption = Annotated[str, typer.Option("--success-region", help=SUCCESS_REGION_HELP)]
# Typer renders help with rich markup, where "[ray]" would be read as a style tag and vanish.
BackendOption = Annotated[str, typer.Option("--backend", help=BACKEND_HELP.replace("[", "\\["))]
RayAddressOption = Annotated[Optional[str], typer.Option("--ray-address", help=RAY_ADDRESS_HELP)]


def fail(message: str) -> NoReturn:
    """Print a clear error and exit with status 2 (bad input), no traceback."""
    typer.secho(f"error: {' '.join(message.split())}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=USER_ERROR_EXIT)


def require_positive(*options: tuple[str, int | None]) -> None:
    """Fail on the first (flag, value) below 1, naming the flag as the user typed it (None: not given)."""
    for flag, value in options:
        if value is not None and value < 1:
            fail(f"{flag} {value}: must be >= 1")


class UserErrorGroup(TyperGroup):
    """The top command group: a :class:`~objnav.errors.UserError` or an ``OSError`` (missing
    file, no permission, full disk) from any sub-command becomes one ``error:`` line and
    exit status 2; every other exception is a bug and keeps its traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except UserError as err:
            fail(err.line())
        except OSError as err:
            fail(os_error_line(err))
