"""Helpers shared by the CLI modules: the one place where errors become a line and a status."""

from __future__ import annotations

from typing import Any, NoReturn

import click
import typer
from typer.core import TyperGroup

from objnav.errors import USER_ERROR_EXIT, UserError, os_error_line


def fail(message: str) -> NoReturn:
    """Print a clear error and exit with status 2 (bad input), no traceback."""
    typer.secho(f"error: {' '.join(message.split())}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=USER_ERROR_EXIT)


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
