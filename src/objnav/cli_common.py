"""Helpers shared by the CLI modules."""

from __future__ import annotations

from typing import NoReturn

import typer


def fail(message: str) -> NoReturn:
    """Print a clear error and exit with status 2 (bad input), no traceback."""
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


BACKEND_HELP = "Where the workers run: local (this machine's processes) or ray (Ray actors; pip install 'objnav[ray]')."
RAY_ADDRESS_HELP = ("With --backend ray: auto (the cluster that `ray start` runs on this machine) or HOST:PORT of "
                    "its head node; default: start Ray on this machine alone.")


def parse_backend(kind: str, ray_address: str | None):  # -> objnav.eval.backend.Backend
    """The ``--backend`` / ``--ray-address`` choice, or a one-line error (exit code 2)."""
    from objnav.eval.backend import Backend, BackendError

    try:
        return Backend.parse(kind, ray_address)
    except BackendError as err:
        fail(str(err))
