"""The ``objnav`` command line (typer). Each sub-command is a thin layer over a library call.

Errors are handled once, here at the top (:class:`objnav.cli.common.UserErrorGroup`): bad
input of any command is one ``error:`` line naming the file and field, exit status 2.
"""

from __future__ import annotations

from typing import Optional

import typer
import yaml

from objnav import __version__
from objnav.cli.common import ConfigFileOption, UserErrorGroup
from objnav.cli.data import data_app, scenes_app
from objnav.cli.demo import register_demo_command
from objnav.cli.eval import register_eval_commands
from objnav.cli.experiment import register_experiment_command
from objnav.cli.train import register_train_commands
from objnav.cli.perception import perception_app
from objnav.cli.scenes_user import episodes_app
from objnav.config import to_dict
from objnav.train.config import load_config

app = typer.Typer(cls=UserErrorGroup, help="Object Goal Navigation on a built-in 3-D simulator.", no_args_is_help=True)
config_app = typer.Typer(help="Inspect configuration profiles.", no_args_is_help=True)
app.add_typer(config_app, name="config")
app.add_typer(data_app, name="data")
app.add_typer(scenes_app, name="scenes")
app.add_typer(episodes_app, name="episodes")
app.add_typer(perception_app, name="perception")
register_eval_commands(app)
register_train_commands(app)
register_demo_command(app)
register_experiment_command(app)


@app.callback(invoke_without_command=True)
def main(
    version: bool = typer.Option(False, "--version", help="Print the version and exit.", is_eager=True),
) -> None:
    if version:
        typer.echo(__version__)
        raise typer.Exit()


@config_app.command("show")
def config_show(
    profile: str = typer.Option("cpu", help="Profile: cpu or paper."),
    config_file: ConfigFileOption = None,
    overrides: Optional[list[str]] = typer.Argument(None, help="section.key=value overrides."),
) -> None:
    """Print the resolved configuration as YAML."""
    cfg = load_config(profile, config_file, overrides or [])
    typer.echo(yaml.safe_dump(to_dict(cfg), sort_keys=False))

