"""The learning curve of a run, drawn from its ``metrics.csv`` (matplotlib, no display).

Three panels over training frames: success and SPL (training episodes, mean of the last
``train.stats_window``; periodic val evaluations as markers), distance to success, and
the learner's losses (DrQ: critic and actor losses and the temperature; PPO: value and
action losses). Val numbers are for the picture only: the run's result is ``last.pt``.
"""

from __future__ import annotations

from pathlib import Path

from objnav.fileio import atomic_path
from objnav.train.metrics_log import METRICS_FILE, read_metrics

FIGURE_SIZE = (12.0, 3.6)
DPI = 110
LOSS_COLUMNS = ("critic_loss", "actor_loss", "alpha", "value_loss", "action_loss")


def frames_axis(ax) -> None:
    """Frames as '120k' on the x axis (six-digit tick labels run into each other)."""
    from matplotlib.ticker import FuncFormatter

    ax.set_xlabel("frames")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x / 1000:.0f}k" if x else "0"))


def _series(rows: list[dict], key: str) -> tuple[list[float], list[float]]:
    pts = [(r["frames"], r[key]) for r in rows if r.get(key) is not None]
    return [p[0] for p in pts], [p[1] for p in pts]


def plot_learning_curve(run_dir: Path | str, out_png: Path | str | None = None) -> Path:
    """Draw ``run_dir/metrics.csv`` into ``out_png`` (default ``run_dir/learning_curve.png``)."""
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state

    run_dir = Path(run_dir)
    out = Path(out_png) if out_png is not None else run_dir / "learning_curve.png"
    rows = read_metrics(run_dir / METRICS_FILE)
    if not rows:
        raise ValueError(f"{run_dir / METRICS_FILE}: no rows to plot")
    fig = Figure(figsize=FIGURE_SIZE, dpi=DPI)
    axes = fig.subplots(1, 3)
    ax = axes[0]
    for key, style, label in (("train_success", "-", "train success"), ("train_spl", "-", "train SPL"),
                              ("eval_success", "o-", "val success"), ("eval_spl", "s-", "val SPL")):
        x, y = _series(rows, key)
        if x:
            ax.plot(x, y, style, label=label, markersize=4)
    ax.set_ylim(0.0, 1.0)
    ax.set_title("success / SPL")
    ax.legend(fontsize="small")
    ax = axes[1]
    for key, style, label in (("train_dts", "-", "train"), ("eval_dts", "o-", "val")):
        x, y = _series(rows, key)
        if x:
            ax.plot(x, y, style, label=label, markersize=4)
    ax.set_title("distance to success (m)")
    ax.legend(fontsize="small")
    ax = axes[2]
    for key in LOSS_COLUMNS:
        x, y = _series(rows, key)
        if x:
            ax.plot(x, y, label=key)
    ax.set_title("learner")
    if ax.lines:
        ax.legend(fontsize="small")
    for ax in axes:
        frames_axis(ax)
        ax.grid(alpha=0.3)
    fig.suptitle(run_dir.name)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    return out
