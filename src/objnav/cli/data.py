"""``objnav data ...`` and ``objnav scenes ...``: build the dataset, look at houses."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Optional

import numpy as np
import typer

from objnav.cli.common import (DATASET_ROOT, UP_AXIS_AUTO, CategoryMapOption, QuietOption, RootOption, ScenesOption,
                               UpAxisOption, fail)
from objnav.cli.scenes_user import check_pair, scene_settings, user_errors
from objnav.config import ConfigError
from objnav.train.config import load_config

if TYPE_CHECKING:
    from objnav.task.split_stats import SplitStats, ValueSpread

data_app = typer.Typer(help="Build and describe the built-in ObjectNav dataset.", no_args_is_help=True)
scenes_app = typer.Typer(help="Look at scenes: top-down plans and first-person views.", no_args_is_help=True)



@data_app.command("build")
def data_build(
    root: RootOption = DATASET_ROOT,
    split: Optional[list[str]] = typer.Option(None, "--split", help="Splits to build (default: all)."),
    quiet: QuietOption = False,
) -> None:
    """Build the default dataset deterministically (only what is missing)."""
    from objnav.task.dataset import SPLITS, build_dataset

    splits = split or list(SPLITS)
    unknown = [s for s in splits if s not in SPLITS]
    if unknown:
        fail(f"unknown split '{unknown[0]}' (choose from {', '.join(SPLITS)})")
    manifest = build_dataset(root, splits, progress=not quiet)
    for name, info in manifest.get("splits", {}).items():
        typer.echo(f"{name}: {len(info['houses'])} houses, {info['episodes']} episodes under {root}")


@data_app.command("stats")
def data_stats(
    root: RootOption = DATASET_ROOT,
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a Markdown table."),
) -> None:
    """Describe the built dataset (the README's dataset table)."""
    from objnav.task.dataset import dataset_stats

    stats = dataset_stats(root)
    typer.echo(json.dumps({split: s.as_dict() for split, s in stats.items()}, indent=1) if as_json
               else dataset_table(stats))


def dataset_table(stats: Mapping[str, SplitStats]) -> str:
    """The README's dataset table (Markdown) from :func:`objnav.task.dataset.dataset_stats`."""
    from objnav.sim.categories import GOAL_CATEGORIES

    from objnav.task.dataset import SPLITS

    names = [s for s in SPLITS if s in stats] + [s for s in stats if s not in SPLITS]
    splits = [stats[s] for s in names]

    def cells(value: Callable[[SplitStats], object]) -> str:
        return " | ".join(str(value(s)) for s in splits)

    def span(spread: Callable[[SplitStats], ValueSpread], fmt: str) -> str:
        return cells(lambda s: f"{spread(s).min:{fmt}} / {spread(s).median:{fmt}} / {spread(s).max:{fmt}}")

    rows = [
        "| | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
        "| houses | " + cells(lambda s: s.houses) + " |",
        "| episodes | " + cells(lambda s: s.episodes) + " |",
        "| rooms per house (min / median / max) | " + span(lambda s: s.rooms_per_house, ".0f") + " |",
        "| navigable area m2 (min / median / max) | " + span(lambda s: s.navigable_area_m2, ".1f") + " |",
        "| objects per room (mean) | " + cells(lambda s: f"{s.objects_per_room.mean:.1f}") + " |",
        "| objects per room (min / median / max) | " + span(lambda s: s.objects_per_room, ".0f") + " |",
        "| share of objects that are goal objects | " + cells(lambda s: f"{s.goal_object_share:.2f}") + " |",
        "| start geodesic distance m (min / median / max) | " + span(lambda s: s.start_geodesic_m, ".2f") + " |",
        "| largest start-to-target distance m (sizes the global map) | "
        + cells(lambda s: f"{s.max_start_to_target_m:.2f}") + " |",
        "| share of episodes with geodesic/Euclidean >= 1.05 | " + cells(lambda s: f"{s.share_ratio_ge_1_05:.2f}")
        + " |",
    ]
    for cat in GOAL_CATEGORIES:
        rows.append(f"| {cat}: objects / episodes | "
                    + cells(lambda s: f"{s.objects_per_category[cat]} / {s.episodes_per_category[cat]}") + " |")
    rows += ["", "| non-goal objects (distractors, clutter) | " + " | ".join(names) + " |",
             "|---|" + "---|" * len(names)]
    others = sorted({c for s in splits for c in s.objects_per_category if c not in GOAL_CATEGORIES},
                    key=lambda c: (-sum(s.objects_per_category.get(c, 0) for s in splits), c))  # ties: by name
    for cat in others:
        rows.append(f"| {cat} | " + cells(lambda s: s.objects_per_category.get(cat, 0)) + " |")
    return "\n".join(rows)


def _resolve_scene(scene: str, root: Path) -> Path:
    path = Path(scene)
    if path.is_dir():
        fail(f"{path}: a folder, not a scene (give a .glb file, SPLIT/HOUSE, or a scene_id with --scenes FOLDER)")
    if path.suffix == ".glb":
        if not path.is_file():
            fail(f"{path}: scene file not found")
        return path
    from objnav.task.dataset import scene_path, ensure_dataset

    if "/" not in scene:
        fail(f"scene '{scene}': give a .glb path or SPLIT/HOUSE (e.g. val/house_200000)")
    split, house = scene.split("/", 1)
    ensure_dataset(root, split)
    path = scene_path(root, split, house)
    if not path.is_file():
        fail(f"{path}: no house '{house}' in split '{split}'")
    return path


@scenes_app.command("show")
def scenes_show(
    scene: str = typer.Argument(..., help="A .glb file, SPLIT/HOUSE of the dataset (e.g. val/house_200000), or a "
                                          "scene_id under --scenes."),
    out: Path = typer.Option(..., "--out", help="PNG file to write."),
    root: RootOption = DATASET_ROOT,
    start: Optional[str] = typer.Option(None, help="First-person pose 'x,y,yaw_deg' (default: a telling view)."),
    up_axis: UpAxisOption = UP_AXIS_AUTO,
    profile: str = typer.Option("paper", help="Config profile giving the camera (resolution, FOV, height)."),
    seed: int = typer.Option(0, help="Seed for picking the default view."),
    scenes: ScenesOption = None,
    episodes: Optional[Path] = typer.Option(None, "--episodes", help="Episode file: view from the scene's first "
                                                                     "episode start (needs --scenes)."),
    category_map: CategoryMapOption = None,
) -> None:
    """Draw the top-down plan and an RGB / depth / semantic panel of a scene."""
    from objnav.sim.pictures import best_view, save_scene_picture
    from objnav.sim.render import Renderer, texture_seed
    from objnav.sim.scene_source import load_any_scene
    from objnav.task.houses import build_navgrid

    check_pair(scenes, episodes, scenes_alone=True)
    given = _parse_start(start) if start else None  # before any work: a typo fails at once
    with user_errors():
        cfg = load_config(profile)
        settings = scene_settings(up_axis, category_map)
        path = scenes / scene if scenes is not None else _resolve_scene(scene, root)
        if not path.is_file():
            fail(f"{path}: scene file not found")
        loaded = load_any_scene(path, settings, scenes)
        pose = _episode_start(episodes, scene) if episodes is not None else None
    grid = build_navgrid(loaded, cfg.sim, cfg.embodiment)
    renderer = Renderer.from_config(loaded, cfg.sim, seed=texture_seed(loaded))
    if given is not None:
        _check_start(start, given, grid)
        pose = given
    elif pose is None:
        pose = best_view(renderer, grid, np.random.default_rng(seed), cfg.embodiment.camera_height_m)
    frame = renderer.render(pose[0], pose[1], pose[2], cfg.embodiment.camera_height_m, cfg.sim.camera_tilt_deg)
    save_scene_picture(loaded, out, navgrid=grid, frame=frame, start=pose,
                       depth_range=(cfg.sim.depth_min_m, cfg.sim.depth_max_m))
    typer.echo(f"wrote {out} ({loaded.name}: {loaded.num_triangles} triangles, "
               f"{len(loaded.rooms)} rooms, {len(loaded.objects)} objects, navigable {grid.area_m2:.1f} m2)")


def _parse_start(start: str) -> tuple[float, float, float]:
    """``--start 'x,y,yaw_deg'`` as (x, y, yaw in radians); finite numbers only."""
    try:
        x, y, yaw_deg = (float(v) for v in start.split(","))
    except ValueError:
        fail(f"--start '{start}': expected three numbers x,y,yaw_deg")
    if not all(np.isfinite((x, y, yaw_deg))):
        fail(f"--start '{start}': x, y and yaw_deg must be finite numbers")
    return (x, y, float(np.radians(yaw_deg)))


def _check_start(start: str, pose: tuple[float, float, float], grid) -> None:  # grid: NavGrid
    """The view is rendered from where the robot could stand: inside the house, on the navigable area."""
    xy = np.array(pose[:2])
    if not grid.in_bounds(grid.world_to_cell(xy)):
        (x0, y0), (rows, cols) = grid.origin, grid.shape
        fail(f"--start '{start}': ({xy[0]:g}, {xy[1]:g}) is outside the house (x {x0:.2f} to "
             f"{x0 + cols * grid.cell_m:.2f} m, y {y0:.2f} to {y0 + rows * grid.cell_m:.2f} m)")
    if not grid.is_navigable(xy):
        fail(f"--start '{start}': ({xy[0]:g}, {xy[1]:g}) is off the navigable area (inside a wall or furniture, "
             "or too close to one for the robot)")


def _episode_start(episodes: Path, scene_id: str) -> tuple[float, float, float]:
    """The start pose of the first episode of ``scene_id`` in an episode file."""
    from objnav.task.episodes import load_episodes

    for ep in load_episodes(episodes):
        if ep.scene_id == scene_id:
            return (ep.start_position[0], ep.start_position[1], ep.start_heading)
    fail(f"{episodes}: no episode of scene '{scene_id}'")



@scenes_app.command("frames")
def scenes_frames(
    scenes: list[str] = typer.Argument(..., help="SPLIT/HOUSE names (e.g. val/house_200000) or .glb files."),
    out: Path = typer.Option(..., "--out", help="PNG file to write."),
    root: RootOption = DATASET_ROOT,
    profile: str = typer.Option("paper", help="Config profile giving the camera (resolution, FOV, height)."),
    seed: int = typer.Option(0, help="Seed for picking each view."),
) -> None:
    """A row of first-person frames (RGB over semantic), per scene the view with the most objects."""
    from objnav.sim.gltf_io import SceneFileError, load_scene
    from objnav.sim.pictures import best_view, save_frame_row
    from objnav.sim.render import Renderer, texture_seed
    from objnav.task.houses import build_navgrid

    try:
        cfg = load_config(profile)
    except ConfigError as err:
        fail(str(err))
    frames, titles = [], []
    for scene in scenes:
        try:
            loaded = load_scene(_resolve_scene(scene, root))
        except SceneFileError as err:
            fail(str(err))
        renderer = Renderer.from_config(loaded, cfg.sim, seed=texture_seed(loaded))
        eye = cfg.embodiment.camera_height_m
        pose = best_view(renderer, build_navgrid(loaded, cfg.sim, cfg.embodiment), np.random.default_rng(seed), eye,
                         prefer="objects")
        frames.append(renderer.render(pose[0], pose[1], pose[2], eye, cfg.sim.camera_tilt_deg))
        titles.append(loaded.name)
    save_frame_row(frames, titles, out)
    typer.echo(f"wrote {out} ({len(frames)} frames)")
