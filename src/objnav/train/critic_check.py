"""Do a DrQ run's Q-values track the returns its policy really gets?

A critic that has learned anything predicts, for each decision (s_t, a_t) its actor takes,
about the discounted return that follows. This check runs the checkpoint's actor (sampling,
as in training) on fresh episodes, and compares at every decision

    Q(s_t, a_t) = min_j Q_j(s_t, a_t)                         (centre crop, as when acting)
    G_t = r_t + sum_{k>=1} gamma^k (r_{t+k} - alpha log pi(a_{t+k} | s_{t+k}))

with r the shaped decision reward the critic is trained on (``drq.reward_scale``,
``drq.reward_clip``) and SAC's entropy term, which the target of equation (1) holds too.
An episode cut by the step limit is not terminal: its G is bootstrapped from the critic's
soft value at the last state, V(s_T) = mean_k [min_j Q_j(s_T, a_k) - alpha log pi(a_k | s_T)].
Terminal episodes (a STOP) give exact returns; the report gives both sets.

Numbers: Pearson correlation of Q and G, their means and the mean error Q - G (an
overestimating critic, the failure the clipped double Q is meant to prevent, shows a
positive error), the least-squares slope of G on Q, and mean G per decile of Q.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
import torch

from objnav.errors import UserError
from objnav.fileio import atomic_write_bytes, atomic_write_text

if TYPE_CHECKING:
    from objnav.task.dataset import SplitSpec

VALUE_SAMPLES = 8  # actions drawn at s_T for the soft value of a cut episode
Q_DECILES = 10
CRITIC_CHECK_EPISODES_PER_SCENE = 8  # the default: 40 episodes over the 5 val houses
REPORT_FILE, DECISIONS_FILE, PLOT_FILE = "critic_check.md", "critic_check.json", "critic_check.png"


class CriticCheckError(UserError, ValueError):
    """A run that cannot be checked (no checkpoint, not a DrQ run)."""


@dataclass
class CriticFit:
    """How well Q predicts G over a set of decisions."""

    decisions: int
    episodes: int
    pearson_r: float
    mean_q: float
    mean_return: float
    mean_error: float  # mean of Q - G
    slope: float  # least-squares slope of G on Q (1: calibrated in scale)
    decile_q: list[float]
    decile_return: list[float]


@dataclass
class CriticCheck:
    """The check of one run: its settings, the fits and where the numbers came from."""

    run_dir: str
    checkpoint_frames: int
    split: str
    gamma: float
    alpha: float
    success: float
    all: CriticFit
    terminal: CriticFit | None
    command: str = ""
    git_commit: str | None = None
    git_dirty: bool | None = None


def fit(q: np.ndarray, g: np.ndarray, episodes: int) -> CriticFit:
    """Compare predictions ``q`` with returns ``g`` (same length, at least two decisions)."""
    q, g = np.asarray(q, np.float64), np.asarray(g, np.float64)
    r = float(np.corrcoef(q, g)[0, 1]) if q.std() > 0 and g.std() > 0 else float("nan")
    var_q = float(((q - q.mean()) ** 2).sum())
    slope = float(((q - q.mean()) * (g - g.mean())).sum() / var_q) if var_q > 0 else float("nan")
    order = np.argsort(q, kind="stable")
    bins = [b for b in np.array_split(order, min(Q_DECILES, len(q))) if len(b)]
    return CriticFit(len(q), episodes, r, float(q.mean()), float(g.mean()), float((q - g).mean()), slope,
                     [float(q[b].mean()) for b in bins], [float(g[b].mean()) for b in bins])


def soft_returns(rewards: np.ndarray, log_probs: np.ndarray, alpha: float, gamma: float,
                 bootstrap: float) -> np.ndarray:
    """G_t of the module docstring for one episode's T decisions; ``bootstrap`` is V(s_T)
    (0 for a terminal episode)."""
    out = np.zeros(len(rewards))
    ahead = bootstrap  # G_{t+1} plus the entropy term of decision t+1, seen from t+1
    for t in range(len(rewards) - 1, -1, -1):
        out[t] = rewards[t] + gamma * ahead
        ahead = out[t] - alpha * log_probs[t]
    return out


def evaluate_decisions(agent: Any, obs: np.ndarray, actions: np.ndarray, goal: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Q(s_t, a_t) and log pi(a_t | s_t) for an episode's T decisions (``obs`` holds the T + 1
    stored policy inputs), and the soft value of s_T, by ``agent`` (a :class:`DrqAgent`)."""
    from objnav.agents.learned import decode_map

    maps = torch.stack([decode_map(o) for o in obs])
    goals = torch.full((len(obs),), goal, dtype=torch.long)
    t = len(actions)
    q, log_pi = agent.judge(maps[:t], goals[:t], torch.as_tensor(actions))
    value = agent.soft_value(maps[t:], goals[t:], VALUE_SAMPLES)
    return q.cpu().numpy(), log_pi.cpu().numpy(), float(value[0])


def run_critic_check(run_dir: Path | str, *, root: Path | str, split: "str | SplitSpec" = "val",
                     episodes_per_scene: int = CRITIC_CHECK_EPISODES_PER_SCENE,
                     out: Path | str | None = None, progress: bool = True,
                     notice: Callable[[str], None] = print) -> CriticCheck:
    """Run the check on ``run_dir``'s ``last.pt`` over ``episodes_per_scene`` episodes of each
    house of ``split`` (evenly spread over its plan); write the report into ``out``."""
    from objnav.agents.drq import DrqAgent
    from objnav.checkpoints import read_checkpoint
    from objnav.config import from_dict
    from objnav.eval.plan import select_episodes
    from objnav.task.dataset import load_split
    from objnav.train.checkpoint import LAST_CHECKPOINT
    from objnav.train.config import Config
    from objnav.train.episodes import StreamState
    from objnav.train.workers import InlinePool, WorkerSpec, WorkUnit

    run_dir, root = Path(run_dir), Path(root)
    path = run_dir / LAST_CHECKPOINT
    if not path.is_file():
        raise CriticCheckError(f"{path}: no checkpoint (train the run first)", file=path)
    ckpt = read_checkpoint(path)
    if ckpt.kind != "drq":
        raise CriticCheckError(f"{path}: a {ckpt.kind} run; the critic check is for DrQ runs", file=path)
    cfg = from_dict(Config, ckpt.config, source=str(path))
    agent = DrqAgent(cfg.drq, ckpt.in_channels, seed=cfg.seed)
    agent.load_state_dict(ckpt.learner)
    plan = select_episodes(load_split(root, split), episodes_per_scene)
    pool = InlinePool(WorkerSpec(cfg, "drq", ckpt.in_channels, root / "scenes", [plan]))
    policy = agent.acting_state()
    state = StreamState(0, len(plan), cfg.seed, order=list(range(len(plan))))
    alpha, gamma = agent.alpha.item(), float(cfg.drq.gamma)
    rows: list[dict[str, Any]] = []
    successes = 0
    from tqdm import tqdm

    bar = tqdm(total=len(plan), unit="episode", desc="critic check", disable=not progress)
    try:
        for i in range(len(plan)):
            pool.submit(WorkUnit(0, state, 0, policy if i == 0 else None, min_decisions=1, sample=True))
            result = pool.gather()[0]
            state = result.stream_state
            for ep in result.episodes:
                rewards = agent.shape_reward(torch.as_tensor(ep.rewards)).numpy()
                q, log_pi, value = evaluate_decisions(agent, ep.obs, ep.actions, ep.goal)
                g = soft_returns(rewards, log_pi, alpha, gamma, 0.0 if ep.terminal else value)
                successes += int(ep.stats.success)
                rows += [{"episode_id": ep.stats.episode_id, "t": t, "q": float(q[t]), "return": float(g[t]),
                          "terminal": ep.terminal, "success": ep.stats.success} for t in range(len(q))]
            bar.update(1)
    finally:
        bar.close()
        pool.close()
    check = _summarise(rows, run_dir, ckpt.frames, str(getattr(split, "name", split)), gamma, alpha, successes / max(1, len(plan)))
    if out is not None:
        write_report(check, rows, Path(out))
        notice(f"critic check: r = {check.all.pearson_r:.3f} over {check.all.decisions} decisions; "
               f"report in {Path(out) / REPORT_FILE}")
    return check


def _summarise(rows: list[dict[str, Any]], run_dir: Path, frames: int, split: str, gamma: float, alpha: float,
               success: float) -> CriticCheck:
    if len(rows) < 2:
        raise CriticCheckError(f"{run_dir}: only {len(rows)} decisions; check more episodes")

    def subset(keep: Callable[[dict[str, Any]], bool]) -> CriticFit | None:
        chosen = [r for r in rows if keep(r)]
        if len(chosen) < 2:
            return None
        return fit(np.array([r["q"] for r in chosen]), np.array([r["return"] for r in chosen]),
                   len({r["episode_id"] for r in chosen}))

    everything = subset(lambda r: True)
    assert everything is not None
    return CriticCheck(str(run_dir), int(frames), split, gamma, alpha, success, everything,
                       subset(lambda r: bool(r["terminal"])))


def write_report(check: CriticCheck, rows: list[dict[str, Any]], out: Path) -> None:
    """``critic_check.md`` (the numbers), ``.json`` (they and every decision), ``.png``."""
    import shlex
    import sys

    from objnav.eval.provenance import git_commit

    check = replace(check, command=shlex.join(["objnav", *sys.argv[1:]]), **git_commit())
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / DECISIONS_FILE, json.dumps({"check": asdict(check), "decisions": rows}, indent=1) + "\n")
    dirty = " (with uncommitted changes)" if check.git_dirty else ""
    lines = [f"# Critic check of `{check.run_dir}` ({check.checkpoint_frames} frames)", "",
             f"Made by `{check.command}` at commit `{check.git_commit}`{dirty}.", "",
             f"Actor sampling, {check.split} split; gamma {check.gamma}, alpha {check.alpha:.4g}; "
             f"success of these episodes {check.success:.3f}. Q = min_j Q_j(s_t, a_t); G = the soft "
             "discounted return that followed (episodes cut by the step limit bootstrapped from V(s_T)).", "",
             "| decisions | episodes | Pearson r | mean Q | mean G | mean Q - G | slope of G on Q |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name, f in (("all", check.all), ("terminal episodes only", check.terminal)):
        if f is not None:
            lines.append(f"| {name} ({f.decisions}) | {f.episodes} | {f.pearson_r:.3f} | {f.mean_q:.3f} | "
                         f"{f.mean_return:.3f} | {f.mean_error:+.3f} | {f.slope:.3f} |")
    lines += ["", "Mean G per decile of Q (all decisions):", "", "| decile | mean Q | mean G |", "|---:|---:|---:|"]
    lines += [f"| {i + 1} | {q:.3f} | {g:.3f} |" for i, (q, g) in
              enumerate(zip(check.all.decile_q, check.all.decile_return))]
    atomic_write_text(out / REPORT_FILE, "\n".join(lines) + "\n")
    _plot(rows, check, out / PLOT_FILE)


def _plot(rows: list[dict[str, Any]], check: CriticCheck, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    q = np.array([r["q"] for r in rows])
    g = np.array([r["return"] for r in rows])
    term = np.array([bool(r["terminal"]) for r in rows])
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(q[term], g[term], s=6, alpha=0.5, label="terminal episodes")
    if (~term).any():
        ax.scatter(q[~term], g[~term], s=6, alpha=0.5, label="cut by the step limit")
    ax.plot(check.all.decile_q, check.all.decile_return, "k-o", ms=3, label="decile means")
    lo, hi = float(min(q.min(), g.min())), float(max(q.max(), g.max()))
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="G = Q")
    ax.set_xlabel("Q(s, a)")
    ax.set_ylabel("return G that followed")
    ax.set_title(f"r = {check.all.pearson_r:.2f}, mean Q - G = {check.all.mean_error:+.2f}"
                 if math.isfinite(check.all.pearson_r) else "critic check")
    ax.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
