"""Would a narrow band make the planner's fast marches cheaper without changing a single value?

    python benchmarks/fmm_band.py [--agent NAME] [--checkpoint PATH] [--episodes N] [--json]

scikit-fmm's ``narrow=B`` stops a march once its front passes B metres. Values below B are
then bit-identical to the whole march (the same cells are accepted in the same order; this
script checks it on every march), so a band that covers every value the planner reads
would keep every agent's steps, and the committed evaluations, exactly as they are. The
planner reads a field at the cells one forward step from the agent (the short-term goal,
lookahead, the re-use proof), on the call that computes it and on later calls that re-use
it. So this runs the agent (as ``agent_speed.py`` does, one thread) and records every
march the planner makes: its inputs and the largest finite value read at the agent's
candidate cells over the field's life. Then it marches each again and reports CPU time,
split into window and whole-map marches:

* ``full``: the march as the planner makes it;
* ``needed band``: with B = the largest value read + one step + two cells, and the field
  cropped to the goal's box grown by B (no cell outside it can be below B): the best an
  exact band could do, since it knows the answer before marching;
* ``estimated band``: B = 1.5 x the straight-line distance from the agent to the goal + 1 m,
  known before marching, plus a whole march each time B falls short of the needed band.

It also counts marches whose inputs equal one of the previous few marches' (what memoising
fields could skip). Prints the ratios to ``full`` (below 1: cheaper). Not a test: CPU time
on a shared VM.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import agent_speed  # noqa: E402  (single_thread, AgentRun, episode_indices)

ESTIMATE_FACTOR = 1.5  # estimated band: this x the straight-line distance ...
ESTIMATE_EXTRA_M = 1.0  # ... plus this
EXTRA_CELLS = 2  # needed band: the largest value read + one step + this many cells
CROP_MARGIN_CELLS = 3  # cells beyond the band's radius kept by the crop (the order-2 stencil)
REPEAT_LOOKBACK = 5  # a march repeats when its inputs equal one of this many before it


@dataclass
class March:
    traversable: Any  # window-shaped bool, as the planner passed it
    goal: Any  # window-shaped bool
    whole_map: bool
    agent_rc: Any = None  # window cell units, at the call that computed the field
    largest_read_m: float = 0.0  # largest finite value read at candidate cells over its life


class Recorder:
    """Wraps the planner's ``distance_field`` and ``_best_cell`` for the run (nothing else changes)."""

    def __init__(self, map_cells: int) -> None:
        import objnav.planning.fields as fields

        self.fields, self.map_cells = fields, map_cells
        self.original_field, self.original_best = fields.distance_field, fields.FieldPlanner._best_cell
        self.marches: list[March] = []
        self._by_field: dict[int, tuple[Any, March]] = {}

    def __enter__(self) -> "Recorder":
        original_field, original_best = self.original_field, self.original_best

        def distance_field(traversable: Any, goal: Any, cell_m: float, order: int = 2) -> Any:
            out = original_field(traversable, goal, cell_m, order)
            march = March(traversable.copy(), goal.copy(), whole_map=goal.size >= self.map_cells)
            self.marches.append(march)
            self._by_field[id(out)] = (out, march)
            return out

        def best_cell(planner: Any, fmm: Any, los: Any, cand: Any, local: Any, window: Any) -> Any:
            import numpy as np

            hit = self._by_field.get(id(fmm))
            if hit is not None and hit[0] is fmm:
                march = hit[1]
                if march.agent_rc is None:
                    march.agent_rc = local.copy()
                if len(cand):
                    values = fmm[cand[:, 0], cand[:, 1]]
                    values = values[np.isfinite(values)]
                    if values.size:
                        march.largest_read_m = max(march.largest_read_m, float(values.max()))
            return original_best(planner, fmm, los, cand, local, window)

        self.fields.distance_field = distance_field
        self.fields.FieldPlanner._best_cell = best_cell
        return self

    def __exit__(self, *exc: object) -> None:
        self.fields.distance_field = self.original_field
        self.fields.FieldPlanner._best_cell = self.original_best


def timed_march(march: March, cell_m: float, order: int, band_m: float = 0.0, crop: Any = None) -> tuple[float, Any]:
    """CPU seconds and the masked result of one scikit-fmm march of the recorded inputs."""
    import numpy as np
    import numpy.ma as ma
    import skfmm

    free, goal = march.traversable | march.goal, march.goal
    if crop is not None:
        free, goal = free[crop], goal[crop]
    phi = ma.masked_array(np.where(goal, 0.0, 1.0), mask=~free)
    start = time.process_time()
    out = skfmm.distance(phi, dx=cell_m, order=order, narrow=band_m)
    return time.process_time() - start, out


def goal_crop(goal: Any, band_m: float, cell_m: float) -> tuple[slice, slice]:
    """The goal's box grown by the band's radius: every cell below the band lies inside."""
    import numpy as np

    rows, cols = np.nonzero(goal)
    grow = int(np.ceil(band_m / cell_m)) + CROP_MARGIN_CELLS
    height, width = goal.shape
    return (slice(max(0, rows.min() - grow), min(height, rows.max() + 1 + grow)),
            slice(max(0, cols.min() - grow), min(width, cols.max() + 1 + grow)))


def replay(marches: list[March], cell_m: float, step_m: float, order: int) -> dict[str, dict[str, Any]]:
    """Each recorded march again: full, needed band, estimated band; identity checked."""
    import numpy as np
    import numpy.ma as ma

    out: dict[str, dict[str, Any]] = {}
    for i, march in enumerate(marches):
        if march.agent_rc is None or not march.goal.any():
            continue  # a field no candidate read (replaced at once), or no goal
        row = out.setdefault("whole map" if march.whole_map else "window", dict(
            marches=0, full_s=0.0, needed_s=0.0, estimated_s=0.0, estimate_short=0, bands_differing=0, repeats=0))
        row["marches"] += 1
        row["repeats"] += any(m.goal.shape == march.goal.shape and np.array_equal(m.goal, march.goal)
                              and np.array_equal(m.traversable, march.traversable)
                              for m in marches[max(0, i - REPEAT_LOOKBACK):i])
        full_s, full = timed_march(march, cell_m, order)
        needed_m = march.largest_read_m + step_m + EXTRA_CELLS * cell_m
        crop = goal_crop(march.goal, needed_m, cell_m)
        needed_s, banded = timed_march(march, cell_m, order, needed_m, crop)
        inside = ~ma.getmaskarray(banded)
        if not np.array_equal(ma.getdata(full)[crop][inside], ma.getdata(banded)[inside]):
            row["bands_differing"] += 1
        rows, cols = np.nonzero(march.goal)
        straight_m = float(np.min(np.hypot(rows + 0.5 - march.agent_rc[0], cols + 0.5 - march.agent_rc[1]))) * cell_m
        estimate_m = ESTIMATE_FACTOR * straight_m + ESTIMATE_EXTRA_M
        estimated_s, _ = timed_march(march, cell_m, order, estimate_m, goal_crop(march.goal, estimate_m, cell_m))
        if estimate_m < needed_m:
            row["estimate_short"] += 1
            estimated_s += full_s
        row["full_s"] += full_s
        row["needed_s"] += needed_s
        row["estimated_s"] += estimated_s
    for row in out.values():
        row["needed_ratio"] = row["needed_s"] / row["full_s"]
        row["estimated_ratio"] = row["estimated_s"] / row["full_s"]
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="drq", help="agent name (objnav.agents.registry)")
    parser.add_argument("--checkpoint", default="models/drq_cpu.pt", help="checkpoint of a learned agent")
    parser.add_argument("--episodes", type=int, default=6, help="val episodes, spread as agent_speed.py spreads them")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    agent_speed.single_thread()
    import torch

    from objnav.agents.registry import LAZY_FACTORIES

    torch.set_num_threads(1)
    runner = agent_speed.AgentRun(args.agent, "cpu", [], args.checkpoint if args.agent in LAZY_FACTORIES else None)
    cfg = runner.cfg
    with Recorder(cfg.mapping.global_cells ** 2) as recorder:
        for index in agent_speed.episode_indices(args.episodes):
            runner.episode(index)
    rows = replay(recorder.marches, cfg.mapping.cell_m, cfg.embodiment.forward_step_m, cfg.planner.fmm_order)
    result = {"benchmark": "fmm_band", "agent": args.agent, "checkpoint": runner.checkpoint,
              "episodes": runner.episodes, "steps": runner.steps, "commit": agent_speed.short_commit(), "rows": rows}
    if args.json:
        print(json.dumps(result, indent=2))
        return result
    print(f"{args.agent} on {runner.episodes} val episodes, {runner.steps} steps, commit {result['commit']}")
    print("marches | count | full CPU s | needed band / full | estimated band / full (short) | bands differing "
          "| inputs repeated")
    for name, r in rows.items():
        print(f"  {name} | {r['marches']} | {r['full_s']:.2f} | {r['needed_ratio']:.2f} | "
              f"{r['estimated_ratio']:.2f} ({r['estimate_short']}) | {r['bands_differing']} | {r['repeats']}")
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
