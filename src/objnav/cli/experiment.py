"""``objnav experiment table1|table2|table3|seeds``: a thin layer over :func:`objnav.experiments.run_table`.

Mounted in :mod:`objnav.cli` with ``register_experiment_command(app)``.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Optional

import typer

from objnav.cli.common import (DATASET_ROOT, DEFAULT_EVAL_WORKERS, LOCAL_BACKEND, BackendOption, ProfileOption,
                               RayAddressOption, RootOption, fail, require_positive)
from objnav.experiments.specs import SEEDS_PER_ROW


def _show_table(md: Path) -> None:
    """Print a written table (without its provenance) and the files beside it."""
    from objnav.experiments.report import PROVENANCE_HEADING

    typer.echo(md.read_text().split(PROVENANCE_HEADING)[0].rstrip())
    typer.echo(f"wrote {md}, {md.with_suffix('.json')}, {md.parent / (md.stem + '_bars.png')}")


def experiment_command(
    table: str = typer.Argument(..., help="table1 (Random, SemExp, ours), table2 (five splits), table3 "
                                          f"(augmentations) or seeds (Table I's DrQ and SemExp, {SEEDS_PER_ROW} "
                                          "seeds each, against frontier)."),
    profile: ProfileOption = "cpu",
    out: Path = typer.Option(Path("results/paper"), help="Folder of the tables, charts and evaluations."),
    runs: Path = typer.Option(Path("runs/experiments"), help="Folder of the training runs (<runs>/<profile>/<part>)."),
    part: Optional[list[str]] = typer.Option(None, "--part", help="Run only these rows (repeat; e.g. to run parts "
                                                                   "in parallel processes); the table is written "
                                                                   "by a run without --part."),
    frames: Optional[int] = typer.Option(None, "--frames", help="Frame budget per run (default: the profile's)."),
    episodes_per_scene: Optional[int] = typer.Option(None, "--episodes-per-scene",
                                                     help="Val episodes per house (default 200: the paper's 1000 episodes)."),
    workers: int = typer.Option(DEFAULT_EVAL_WORKERS, help="Evaluation worker processes (with --status: "
                                                           "those of the run, for its time left)."),
    overrides: Optional[list[str]] = typer.Argument(None, help="section.key=value overrides for every run."),
    root: RootOption = DATASET_ROOT,
    quiet: bool = typer.Option(False, help="No progress bars."),
    status: bool = typer.Option(False, "--status", help="Print each row's training frames and evaluated "
                                                         "episodes (what a run would resume from); run nothing."),
    so_far: bool = typer.Option(False, "--so-far", help="Write the table from the rows that are done, naming the "
                                                          "rest (as runs land over several sittings); run nothing."),
    backend: BackendOption = LOCAL_BACKEND,
    ray_address: RayAddressOption = None,
) -> None:
    """Train what a table needs, evaluate every row on paired val episodes, write the table (resumable)."""
    from objnav.eval.backend import Backend
    from objnav.experiments.runner import run_table

    if status and so_far:
        fail("--status and --so-far: choose one")
    require_positive(("--episodes-per-scene", episodes_per_scene), ("--workers", workers))
    if so_far:
        from objnav.experiments.status import write_so_far

        if part:
            fail("--so-far writes the whole table from the rows that are done; drop --part")
        _show_table(write_so_far(table, profile, out, runs_dir=runs, frames=frames,
                                 episodes_per_scene=episodes_per_scene, overrides=overrides or [], root=root,
                                 command=shlex.join(["objnav", *sys.argv[1:]])))
        return
    if status:
        from objnav.experiments.status import status_markdown, table_status

        rows = table_status(table, profile, out, runs_dir=runs, parts=part or None, frames=frames,
                            episodes_per_scene=episodes_per_scene, overrides=overrides or [], root=root)
        typer.echo(status_markdown(rows, workers))
        return
    where = Backend.parse(backend, ray_address)
    md = run_table(table, profile, out, runs_dir=runs, parts=part or None, frames=frames,
                   episodes_per_scene=episodes_per_scene, workers=workers, overrides=overrides or [],
                   root=root, progress=not quiet, command=shlex.join(["objnav", *sys.argv[1:]]),
                   notice=typer.echo, backend=where)
    if md is not None:
        typer.echo("")
        _show_table(md)


def register_experiment_command(app: typer.Typer) -> None:
    """Add ``experiment`` to the main app."""
    app.command("experiment")(experiment_command)
