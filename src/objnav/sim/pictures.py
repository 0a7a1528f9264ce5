"""Pictures of a scene: the top-down plan and a first-person RGB / depth / semantic panel.

These are what a user looks at first to trust a house (``objnav scenes show``), so the
plan is drawn from the mesh itself (wall tops, object triangles) and the navigable grid,
not from the generator's bookkeeping; rooms and doors come from the layout when known.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import FancyArrow, Patch  # noqa: E402

from objnav.sim.categories import CATEGORIES, CATEGORY_ID, GOAL_CATEGORIES, STRUCTURE_CATEGORIES  # noqa: E402
from objnav.sim.scene import Scene  # noqa: E402

# Goal categories get saturated colours, distractors muted ones, structure greys.
_GOAL_COLORS = {
    "chair": (0.90, 0.10, 0.10),
    "couch": (0.10, 0.45, 0.90),
    "potted plant": (0.10, 0.70, 0.20),
    "bed": (0.95, 0.55, 0.05),
    "toilet": (0.60, 0.20, 0.80),
    "tv": (0.05, 0.80, 0.80),
}
_STRUCTURE_COLORS = {"wall": (0.35, 0.35, 0.35), "floor": (0.85, 0.85, 0.82),
                     "ceiling": (0.95, 0.95, 0.95), "door frame": (0.55, 0.40, 0.25)}
_ROOM_COLORS = {
    "bedroom": "#f6e8d8", "bathroom": "#dcecf5", "kitchen": "#f7f2d0", "living room": "#e6f0dc",
    "dining room": "#f2e0e8", "office": "#e8e4f4", "hallway": "#eeeeee",
}
NAVIGABLE_RGBA = (0.55, 0.80, 0.55, 0.35)
UP_FACE_MIN_NZ = 0.9  # a wall's top face is horizontal


def category_color(name: str) -> tuple[float, float, float]:
    """A stable colour per category for plans, semantic images and maps."""
    if name in _GOAL_COLORS:
        return _GOAL_COLORS[name]
    if name in _STRUCTURE_COLORS:
        return _STRUCTURE_COLORS[name]
    if name == "void":
        return (0.0, 0.0, 0.0)
    # Distractors: muted, spread over the hue circle by their id.
    hue = (CATEGORY_ID[name] * 0.618034) % 1.0
    rgb = matplotlib.colors.hsv_to_rgb((hue, 0.25, 0.70))
    return tuple(float(c) for c in rgb)


def semantic_palette() -> np.ndarray:
    """(num categories, 3) uint8 colours indexed by semantic id."""
    return np.array([[round(255 * c) for c in category_color(n)] for n in CATEGORIES], dtype=np.uint8)


def colorize_semantic(semantic: np.ndarray) -> np.ndarray:
    """Semantic id image (H, W) -> RGB (H, W, 3) uint8."""
    return semantic_palette()[semantic]


def _xy_triangles(scene: Scene, face_mask: np.ndarray) -> np.ndarray:
    return scene.vertices[scene.faces[face_mask]][:, :, :2]


def draw_plan(ax: plt.Axes, scene: Scene, navgrid=None, start: tuple[float, float, float] | None = None,
              path: np.ndarray | None = None, title: str | None = None) -> None:
    """Top-down plan: rooms, navigable area, walls, doors, objects by category, a start pose."""
    for room in scene.rooms:
        poly = np.asarray(room.polygon)
        ax.fill(poly[:, 0], poly[:, 1], color=_ROOM_COLORS.get(room.room_type, "#f0f0f0"), zorder=0)
        cx, cy = poly.mean(axis=0)
        ax.text(cx, cy, room.room_type, ha="center", va="center", fontsize=6, color="0.35", zorder=5)
    if navgrid is not None:
        h, w = navgrid.navigable.shape
        x0, y0 = navgrid.origin
        overlay = np.zeros((h, w, 4))
        overlay[navgrid.navigable] = NAVIGABLE_RGBA
        ax.imshow(overlay, origin="lower", zorder=1, interpolation="nearest",
                  extent=(x0, x0 + w * navgrid.cell_m, y0, y0 + h * navgrid.cell_m))
    normals_z = _face_normals_z(scene)
    wall_id = CATEGORY_ID["wall"]
    wall_tops = (scene.face_semantic == wall_id) & (normals_z > UP_FACE_MIN_NZ)
    ax.add_collection(PolyCollection(_xy_triangles(scene, wall_tops), facecolors=_STRUCTURE_COLORS["wall"],
                                     edgecolors="none", zorder=3))
    structure = {CATEGORY_ID[n] for n in _STRUCTURE_COLORS} | {0}
    for cid in np.unique(scene.face_semantic):
        if int(cid) in structure:
            continue
        mask = scene.face_semantic == cid
        name = CATEGORIES[int(cid)]
        ax.add_collection(PolyCollection(_xy_triangles(scene, mask), facecolors=category_color(name),
                                         edgecolors="none", alpha=0.9 if name in GOAL_CATEGORIES else 0.6,
                                         zorder=4 if name in GOAL_CATEGORIES else 2))
    for door in scene.doors:
        ax.plot(*door.center, marker="s", color=_STRUCTURE_COLORS["door frame"], markersize=3, zorder=5)
    if path is not None and len(path):
        ax.plot(path[:, 0], path[:, 1], color="k", linewidth=1.0, zorder=6)
    if start is not None:
        x, y, yaw = start
        ax.add_patch(FancyArrow(x, y, 0.5 * np.cos(yaw), 0.5 * np.sin(yaw), width=0.08, color="k", zorder=7))
    lo, hi = scene.bounds
    ax.set_xlim(lo[0] - 0.3, hi[0] + 0.3)
    ax.set_ylim(lo[1] - 0.3, hi[1] + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or scene.name, fontsize=9)
    present = [n for n in GOAL_CATEGORIES if scene.objects_of(n)]
    handles = [Patch(color=category_color(n), label=n) for n in present]
    if handles:
        ax.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)


def _face_normals_z(scene: Scene) -> np.ndarray:
    tri = scene.vertices[scene.faces].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    return np.divide(n[:, 2], norm, out=np.zeros_like(norm), where=norm > 0)


def draw_first_person(axes: list[plt.Axes], frame, depth_range: tuple[float, float]) -> None:
    """RGB, depth and semantic images of one frame side by side."""
    axes[0].imshow(frame.rgb)
    axes[0].set_title("RGB", fontsize=8)
    im = axes[1].imshow(frame.depth, cmap="viridis", vmin=depth_range[0], vmax=depth_range[1])
    axes[1].set_title("depth (m)", fontsize=8)
    plt.colorbar(im, ax=axes[1], fraction=0.035, pad=0.02)
    axes[2].imshow(colorize_semantic(frame.semantic))
    axes[2].set_title("semantic", fontsize=8)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])


def save_scene_picture(scene: Scene, out: Path, navgrid=None, frame=None,
                       start: tuple[float, float, float] | None = None,
                       depth_range: tuple[float, float] = (0.5, 5.0), dpi: int = 130) -> Path:
    """Write the plan (and the first-person panel when ``frame`` is given) to a PNG."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if frame is None:
        fig, ax = plt.subplots(figsize=(6, 5))
        draw_plan(ax, scene, navgrid, start)
    else:
        fig = plt.figure(figsize=(12, 8.0))
        grid = fig.add_gridspec(2, 3, height_ratios=[2.0, 1.3], hspace=0.22, wspace=0.08)
        draw_plan(fig.add_subplot(grid[0, :]), scene, navgrid, start)
        draw_first_person([fig.add_subplot(grid[1, i]) for i in range(3)], frame, depth_range)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out)
    return out


def save_frame_row(frames: list, titles: list[str], out: Path, dpi: int = 130) -> Path:
    """A row of RGB frames with their semantic images underneath, as one PNG."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, len(frames), figsize=(3.2 * len(frames), 5.0), squeeze=False)
    for i, (frame, title) in enumerate(zip(frames, titles)):
        axes[0, i].imshow(frame.rgb)
        axes[0, i].set_title(title, fontsize=8)
        axes[1, i].imshow(colorize_semantic(frame.semantic))
        for ax in axes[:, i]:
            ax.set_xticks([])
            ax.set_yticks([])
    axes[1, 0].set_ylabel("semantic", fontsize=8)
    axes[0, 0].set_ylabel("RGB", fontsize=8)
    fig.tight_layout()
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out)
    return out


VIEW_HEADINGS = 12  # candidate headings when picking a telling first-person view


def best_view(renderer, navgrid, rng: np.random.Generator, camera_height: float,
              candidates: int = 8, prefer: str = "goals") -> tuple[float, float, float]:
    """A navigable pose that looks into the house, for pictures.

    ``prefer="goals"`` favours deep views with goal objects in them; ``"objects"`` favours
    views with many distinct objects (the clutter of a room).
    """
    if prefer not in ("goals", "objects"):
        raise ValueError(f"prefer must be 'goals' or 'objects', got '{prefer}'")
    structure = np.isin(np.arange(len(CATEGORIES)), [CATEGORY_ID[c] for c in STRUCTURE_CATEGORIES])
    best, best_score = None, -1.0
    for x, y in navgrid.sample_navigable(rng, candidates):
        for k in range(VIEW_HEADINGS):
            yaw = 2.0 * np.pi * k / VIEW_HEADINGS
            frame = renderer.render(float(x), float(y), yaw, camera_height)
            score = float(frame.depth.mean()) + 2.0 * float((frame.semantic > 0).mean() > 0)
            if prefer == "goals":
                score += 10.0 * float(np.isin(frame.semantic, np.arange(1, 1 + len(GOAL_CATEGORIES))).mean())
            else:
                objects = frame.instance[~structure[frame.semantic] & (frame.semantic > 0)]
                score += float(len(np.unique(objects)))
            if score > best_score:
                best, best_score = (float(x), float(y), float(yaw)), score
    assert best is not None
    return best
