"""Episode-level failure analysis of Table I's learned rows on v2 (issue 11's evidence).

Reads the committed ``episodes.jsonl`` logs (paired: the same 1000 val episodes) and writes
``failure_analysis.md`` beside this file. Run from the checkout's root:

    python results/paper/failure_analysis.py

Outcomes as ``objnav relabel`` derives them (an episode that used every step is a timeout,
whatever its last action). A "seen, not reached" failure either ran out of steps after the
target was in view, or stopped short of the success region; a stop near the target stopped
within NEAR_MISS_M of the region (DTS below it), i.e. 1-1.5 m from the target: the stop rule
acted on a target estimate a little off the object, not on a wrong object.
"""

from __future__ import annotations

import json
import statistics
import subprocess
from pathlib import Path

NEAR_MISS_M = 0.5
HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
ROWS = {
    "DrQ (ours)": ROOT / "results/paper/evals/drq-240159f",
    "SemExp (PPO)": ROOT / "results/paper/evals/semexp-240763f",
    "Nearest frontier": ROOT / "results/baselines/frontier",
    "Random long-term goal": ROOT / "results/baselines/random-goal",
}
# The split of failures into stops and step-limit endings, for Table I's learned-perception
# rows and Table III's augmentations (all at 1000 paired val episodes).
KIND_ROWS = {
    "Table I": {
        "Nearest frontier": ROOT / "results/baselines/frontier",
        "SemExp (PPO)": ROOT / "results/paper/evals/semexp-240763f",
        "DrQ (ours), 240k frames": ROOT / "results/paper/evals/drq-240159f",
        "DrQ, plain": ROOT / "results/paper/evals/drq_plain-240132f",
        "Random long-term goal": ROOT / "results/baselines/random-goal",
        "DrQ, 240k frames, fixed cadence (evaluation only)": ROOT / "results/paper/evals/drq_fixed_cadence-240159f",
    },
    "Table III": {
        "Flip": ROOT / "results/paper/evals/drq_flip-120500f",
        "Grayscale": ROOT / "results/paper/evals/drq_grayscale-120023f",
        "Random shift": ROOT / "results/paper/evals/drq-120102f",
        "Rotate": ROOT / "results/paper/evals/drq_rotate-120031f",
        # Not rows of Table III: random shift again with seeds 1 and 2 (README, "How much one
        # run moves with its seed alone", "A third seed"), to read the rows' differences against.
        "Random shift, seed 1 (the seed replicate)": ROOT / "results/paper/evals/drq_seed1-120062f",
        "Random shift, seed 2 (the third seed)": ROOT / "results/paper/evals/drq_seed2-120027f",
    },
}
# Bar segments of the picture: (label, colour), in the order of ending_kind's keys.
KINDS = {
    "success": ("success", "#4c9a2a"),
    "wrong_place": ("stop at a wrong place (> 1 m from the target)", "#d1495b"),
    "short": ("stop short of the target (<= 1 m)", "#edae49"),
    "limit_seen": ("ran out of steps, target seen", "#00798c"),
    "limit_unseen": ("ran out of steps, target never in view", "#30638e"),
}


def load(folder: Path) -> dict[str, dict]:
    lines = (folder / "episodes.jsonl").read_text().splitlines()
    return {r["episode_id"]: r for r in map(json.loads, filter(None, lines))}


def step_limit(folder: Path) -> int:
    """The evaluation's step limit, from its run.json."""
    return int(json.loads((folder / "run.json").read_text())["config"]["task"]["max_episode_steps"])


def ending_kind(e: dict, limit: int) -> str:
    """How one episode ended: success, a stop (wrong place or short), or the step limit (seen or not)."""
    if e["success"]:
        return "success"
    if e["steps"] >= limit:
        return "limit_seen" if e["target_seen"] else "limit_unseen"
    return "wrong_place" if e["outcome"] == "false_positive_stop" else "short"


def kinds_section(group: str, rows: dict[str, Path]) -> tuple[list[str], dict[str, dict[str, int]]]:
    """The stops-versus-step-limit table of one group of rows, and its counts for the picture."""
    counts = {}
    for name, folder in rows.items():
        limit = step_limit(folder)
        eps = load(folder).values()
        counts[name] = {k: sum(ending_kind(e, limit) == k for e in eps) for k in KINDS}
    first = "Method" if group == "Table I" else "Augmentation"
    lines = [f"{group}'s rows: failures that are stops, and failures that ran out of steps:", "",
             f"| {first} | failures | stops (wrong place, or short of the target) | "
             "ran out of steps (target seen / never in view) |", "|---|---:|---:|---:|"]
    for name, c in counts.items():
        stops, limit_hits = c["wrong_place"] + c["short"], c["limit_seen"] + c["limit_unseen"]
        lines.append(f"| {name} | {stops + limit_hits} | {stops} | {limit_hits} ({c['limit_seen']} / {c['limit_unseen']}) |")
    return lines + [""], counts


def picture(groups: dict[str, dict[str, dict[str, int]]], path: Path) -> None:
    """Stacked bars: how each row's 1000 episodes end, one panel per table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 1.2 + 0.45 * sum(map(len, groups.values()))),
                             gridspec_kw={"height_ratios": [len(g) for g in groups.values()]})
    for ax, (group, counts) in zip(axes, groups.items()):
        names = list(counts)[::-1]
        left = [0] * len(names)
        for key, (label, colour) in KINDS.items():
            widths = [counts[n][key] for n in names]
            ax.barh(names, widths, left=left, color=colour, label=label)
            left = [a + b for a, b in zip(left, widths)]
        ax.set_xlim(0, max(left))
        ax.set_title(group, loc="left", fontsize=10)
    axes[-1].set_xlabel("episodes of 1000 (paired val episodes)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    logs = {name: load(folder) for name, folder in ROWS.items()}
    ids = sorted(next(iter(logs.values())))
    assert all(sorted(log) == ids for log in logs.values()), "the logs are not paired"
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    out = ["# Failure analysis of Table I's learned-perception rows (dataset v2, 1000 paired val episodes)", "",
           f"Regenerated by `python results/paper/failure_analysis.py` at commit {commit}.", "",
           "| Method | success | false-positive stops | ... of which the target had been seen | seen, not reached "
           f"| ... of which at the step limit | ... of which stops near the target (DTS < {NEAR_MISS_M} m) "
           "| timeouts exploring | median steps, successes | median steps, failures |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, log in logs.items():
        eps = [log[i] for i in ids]
        limit = step_limit(ROWS[name])
        fp = [e for e in eps if e["outcome"] == "false_positive_stop"]
        snr = [e for e in eps if e["outcome"] == "seen_not_reached"]
        at_limit = [e for e in snr if e["steps"] >= limit]
        near = [e for e in snr if e["steps"] < limit and e["dts"] < NEAR_MISS_M]
        timeouts = [e for e in eps if e["outcome"] == "timeout_exploring"]
        won = [e["steps"] for e in eps if e["success"]]
        lost = [e["steps"] for e in eps if not e["success"]]
        out.append(f"| {name} | {len(won)} | {len(fp)} | {sum(e['target_seen'] for e in fp)} | {len(snr)} | "
                   f"{len(at_limit)} | {len(near)} | {len(timeouts)} | {statistics.median(won):.0f} | "
                   f"{statistics.median(lost):.0f} |")
    names = list(logs)
    out += ["", "Episodes won by one method and lost by the other (row method vs column method):", "",
            "| won by row, lost by column | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for a in names:
        cells = [sum(logs[a][i]["success"] and not logs[b][i]["success"] for i in ids) if a != b else "-" for b in names]
        out.append(f"| {a} | " + " | ".join(str(c) for c in cells) + " |")
    both = sum(all(log[i]["success"] for log in logs.values()) for i in ids)
    none = sum(not any(log[i]["success"] for log in logs.values()) for i in ids)
    out += ["", f"Won by all four: {both}; lost by all four: {none}.", ""]
    groups = {}
    for group, rows in KIND_ROWS.items():
        lines, groups[group] = kinds_section(group, rows)
        out += lines
    picture(groups, HERE / "failure_analysis.png")
    out += ["![How the episodes end](failure_analysis.png)"]
    (HERE / "failure_analysis.md").write_text("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
