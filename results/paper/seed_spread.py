"""How far one 120k-frame DrQ run moves with its seed alone, and what that means for the tables.

Reads the committed evaluations of the random-shift config of Tables II and III (split 1,
120k frames) trained with seeds 0, 1 and 2 (README, "How much one run moves with its seed
alone" and "A third seed"), and writes ``seed_spread.md`` and ``seed_spread.png`` beside this
file. Run from the checkout's root:

    python results/paper/seed_spread.py

Nothing is trained or evaluated here, and no table is recomputed. The seed's spread is read
against the other 120k-frame rows (Tables II and III), and turned into a rough number of
seeds per row that a difference of a given size would need before its interval excluded 0:
with a seed standard deviation s, two trained rows of n seeds each differ by about their
true difference plus noise of variance 2 s^2 / n, so a difference d shows at 95% (two-sided)
in 80% of such experiments when n >= 2 (z_0.975 + z_0.8)^2 s^2 / d^2 (a normal
approximation; against a row that is not trained, such as frontier, the factor 2 drops).
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
from pathlib import Path

from scipy import stats

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
EVALS = ROOT / "results/paper/evals"
SEEDS = {
    0: EVALS / "drq-120102f",
    1: EVALS / "drq_seed1-120062f",
    2: EVALS / "drq_seed2-120027f",
}
# The other 120k-frame rows (each one run, seed 0): what the seed's spread is read against.
OTHER_ROWS = {
    "Table II, split 2": EVALS / "drq_split2-120099f",
    "Table II, split 3": EVALS / "drq_split3-120207f",
    "Table II, split 4": EVALS / "drq_split4-120052f",
    "Table II, split 5": EVALS / "drq_split5-120084f",
    "Table III, flip": EVALS / "drq_flip-120500f",
    "Table III, grayscale": EVALS / "drq_grayscale-120023f",
    "Table III, rotate": EVALS / "drq_rotate-120031f",
}
FRONTIER = ROOT / "results/baselines/frontier"
CONFIDENCE = 0.95
POWER = 0.80
# The paper's Table I gap (DrQ 0.637 minus SemExp 0.579) and smaller and larger ones around it.
PAPER_GAP = 0.637 - 0.579
GAPS = (0.02, 0.04, PAPER_GAP, 0.08)
METRICS = (("success", "Success"), ("spl", "SPL"), ("dts", "DTS (m)"))


def summary(folder: Path) -> dict:
    path = folder / "summary.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no evaluation summary (is the evaluation finished?)")
    return json.loads(path.read_text())


def cell(stat: dict) -> str:
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.3f} [{lo:.3f}, {hi:.3f}]"


def seeds_needed(sd: float, gap: float, trained_rows: int) -> int:
    """Seeds per row for a gap to show at CONFIDENCE in POWER of experiments (normal approximation)."""
    z = stats.norm.ppf(1 - (1 - CONFIDENCE) / 2) + stats.norm.ppf(POWER)
    return math.ceil(trained_rows * (z * sd / gap) ** 2)


def sd_interval(sd: float, k: int) -> tuple[float, float]:
    """CONFIDENCE interval of a standard deviation estimated from k values (chi-square, k-1 df)."""
    df = k - 1
    tail = (1 - CONFIDENCE) / 2
    return sd * math.sqrt(df / stats.chi2.ppf(1 - tail, df)), sd * math.sqrt(df / stats.chi2.ppf(tail, df))


def picture(rows: dict[str, dict], seed_names: list[str], frontier: dict, path: Path) -> None:
    """Success with its 95% interval for every 120k-frame run, the seeds' spread shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)[::-1]
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(names) + 1.4))
    seed_means = [rows[n]["success"]["mean"] for n in seed_names]
    ax.axvspan(min(seed_means), max(seed_means), color="#edae49", alpha=0.3,
               label=f"range of the {len(seed_names)} seeds (same config)")
    ax.axvline(frontier["success"]["mean"], color="#30638e", linestyle="--", label="nearest frontier")
    for y, name in enumerate(names):
        s = rows[name]["success"]
        lo, hi = s["ci95"]
        colour = "#d1495b" if name in seed_names else "#333333"
        ax.errorbar(s["mean"], y, xerr=[[s["mean"] - lo], [hi - s["mean"]]], fmt="o", color=colour, capsize=3)
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("val success (1000 paired episodes, 95% bootstrap interval)")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    seed_names = [f"Random shift (split 1), seed {s}" for s in SEEDS]
    rows = {name: summary(folder) for name, folder in zip(seed_names, SEEDS.values())}
    rows |= {name: summary(folder) for name, folder in OTHER_ROWS.items()}
    frontier = summary(FRONTIER)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    out = ["# How far one 120k-frame DrQ run moves with its seed", "",
           f"Regenerated by `python results/paper/seed_spread.py` at commit {commit}; 1000 paired val "
           "episodes each. The seeds are one config (Tables II and III's random shift on split 1, "
           "120k frames, frozen code); the other rows are Tables II and III's, one run each.", "",
           "| Run | " + " | ".join(label for _, label in METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    for name, s in rows.items():
        out.append(f"| {name} | " + " | ".join(cell(s[key]) for key, _ in METRICS) + " |")
    out.append("| *Nearest frontier (not trained)* | " + " | ".join(cell(frontier[k]) for k, _ in METRICS) + " |")

    k = len(SEEDS)
    success = [rows[n]["success"]["mean"] for n in seed_names]
    sd = statistics.stdev(success)
    sd_lo, sd_hi = sd_interval(sd, k)
    others = [rows[n]["success"]["mean"] for n in OTHER_ROWS]
    # One run's own episode noise: the standard error of a success rate over these episodes.
    episodes = rows[seed_names[0]]["episodes"]
    p = statistics.mean(success)
    episode_se = math.sqrt(p * (1 - p) / episodes)
    out += ["", "The seeds' spread of success:", "",
            f"- mean {p:.3f}, range {min(success):.3f} to {max(success):.3f} ({max(success) - min(success):.3f});",
            f"- standard deviation over seeds {sd:.3f} (95% interval from {k} seeds: {sd_lo:.3f} to {sd_hi:.3f});",
            f"- one run's own standard error over its {episodes} episodes is about {episode_se:.3f}: the draw of "
            f"episodes alone would give about {min(1.0, (episode_se / sd) ** 2):.0%} of the seeds' variance, the "
            "rest is the seed's effect on the trained policy;",
            f"- the other 120k-frame rows span {min(others):.3f} to {max(others):.3f} "
            f"({max(others) - min(others):.3f}); {sum(min(success) <= o <= max(success) for o in others)} "
            f"of their {len(others)} success means lie inside the seeds' range.", "",
            f"Seeds per row that a success gap would need to show at {CONFIDENCE:.0%} in {POWER:.0%} of "
            f"experiments, at the measured standard deviation {sd:.3f} (at the ends of its interval in brackets; "
            "measured at 120k frames, Table I's rows train 240k):", "",
            "| Gap in success | two trained rows (e.g. DrQ vs SemExp-PPO) | against frontier (not trained) |",
            "|---|---:|---:|"]
    for gap in GAPS:
        name = f"{gap:.3f}" + (" (the paper's DrQ minus SemExp)" if gap == PAPER_GAP else "")
        both = [seeds_needed(s, gap, 2) for s in (sd, sd_lo, sd_hi)]
        one = [seeds_needed(s, gap, 1) for s in (sd, sd_lo, sd_hi)]
        out.append(f"| {name} | {both[0]} ({both[1]}-{both[2]}) | {one[0]} ({one[1]}-{one[2]}) |")
    picture(rows, seed_names, frontier, HERE / "seed_spread.png")
    out += ["", "![Success of every 120k-frame run](seed_spread.png)"]
    tmp = HERE / "seed_spread.md.tmp"
    tmp.write_text("\n".join(out) + "\n")
    tmp.replace(HERE / "seed_spread.md")
    print("\n".join(out))


if __name__ == "__main__":
    main()
