"""What each of the paper's tables trains and evaluates, as data.

A :class:`Part` is one row: a fixed agent (evaluated only) or a learned one (trained by the
experiment, then evaluated from its ``last.pt``), with the config overrides that make it
differ from the profile. A row may evaluate another row's run with evaluation-only
overrides (Table I's DrQ with ground-truth perception). Parts with the same name and
budget are the same run: Table II's first split is Table III's random-shift row, and also
Table I's DrQ when ``experiment.ablation_frames`` is unset, trained and evaluated once.
The seeds table is not the paper's: Table I's two trained rows again with only the seed
changed (its seed 0 is Table I's own run), so that one run per row is not all there is.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

LEARNED = ("drq", "semexp")
TABLE2_SPLITS = 5  # the paper: five repetitions, each on 10 train houses drawn at random
# Seeds per learned row of the seeds table, fixed before any of its runs: the number
# results/paper/seed_spread.md gives for a gap of the paper's size (0.058 success) to show
# at 95% in 80% of experiments, from three seeds' spread (sd 0.043) at the cpu profile.
SEEDS_PER_ROW = 9
# The tables' metrics, as (summary key, column heading).
METRICS = (("success", "Success ↑"), ("spl", "SPL ↑"), ("dts", "DTS (m) ↓"))
TABLE3_AUGMENTATIONS = (("flip", "Flip"), ("grayscale", "Grayscale"), ("rotate", "Rotate"))


@dataclass(frozen=True)
class Part:
    """One row of a table."""

    name: str  # run and evaluation folder name, shared between tables
    label: str  # the row's name in the table
    agent: str  # registry name of the agent that is evaluated
    overrides: tuple[str, ...] = ()  # "section.key=value" over the profile
    reference: bool = False  # a row the paper's table does not have (shown below a rule)
    eval_overrides: tuple[str, ...] = ()  # over the run's config, for this row's evaluation only
    run: str | None = None  # the part whose run this row evaluates (None: its own)

    @property
    def trained(self) -> bool:
        return self.agent in LEARNED


class Budget(str, enum.Enum):
    """Frames per training run of a table, fixed in the profile before any run."""

    FULL = "full"  # train.total_frames (Table I)
    ABLATION = "ablation"  # experiment.ablation_frames (Tables II and III, every run alike)


@dataclass(frozen=True)
class TableSpec:
    """One table: its parts in the paper's order, what the first column is called, which
    row is ours (differences are given against it) and whether an average row follows."""

    name: str
    title: str
    first_column: str
    parts: tuple[Part, ...]
    ours: str
    average_row: bool = False
    budget: Budget = Budget.FULL
    # Rows that are seeds of one setting, summarised over the seeds: (label, part names);
    # the first group is ours. ``fixed_rows`` are the untrained rows set against each group.
    seed_groups: tuple[tuple[str, tuple[str, ...]], ...] = ()
    fixed_rows: tuple[str, ...] = ()
    paper_table: str | None = None  # whose numbers of the paper go beside it (default: its name)

    def trainer(self, part: Part) -> Part:
        """The part whose run ``part`` evaluates (itself unless ``part.run`` names another)."""
        if part.run is None:
            return part
        return next(p for p in self.parts if p.name == part.run and p.run is None)


OURS = Part("drq", "Our framework (DrQ)", "drq")
# SPEC section 3's two cheap biases off: the paper's plain DrQ (no goal channel, no seed decisions).
PLAIN_DRQ = Part("drq_plain", "DrQ, plain (no goal channel, no seed decisions)", "drq",
                 ("drq.goal_map_channel=false", "drq.seed_decisions=0"), reference=True)
# The same checkpoint as OURS, evaluated with the simulator's semantics instead of the profile's perception.
GT_DRQ = Part("drq_gt", "Our framework (DrQ), ground-truth perception", "drq", reference=True,
              eval_overrides=("perception.kind=gt",), run=OURS.name)


SEMEXP = Part("semexp", "SemExp (PPO)", "semexp")
FRONTIER = Part("frontier", "Nearest frontier", "frontier", reference=True)


def _seed_part(base: Part, seed: int) -> Part:
    """``base`` trained with another seed (nothing else changed); seed 0 is Table I's own run."""
    name = base.name if seed == 0 else f"{base.name}_seed{seed}"
    overrides = (*base.overrides, f"seed={seed}") if seed else base.overrides
    return Part(name, f"{base.label}, seed {seed}", base.agent, overrides)


def _seed_rows(base: Part) -> tuple[Part, ...]:
    return tuple(_seed_part(base, s) for s in range(SEEDS_PER_ROW))


def _split_part(index: int) -> Part:
    """Split ``index`` (1-based) of Table II: its own seed and its own draw of train houses."""
    if index == 1:
        return Part(OURS.name, "Split 1", "drq")
    seed = index - 1
    return Part(f"drq_split{index}", f"Split {index}", "drq", (f"seed={seed}", f"train.houses_seed={seed}"))


TABLES: dict[str, TableSpec] = {
    "table1": TableSpec(
        "table1", "Table I: our framework against the baselines (val split)", "Method",
        (Part("random", "Random", "random"), SEMEXP, OURS, PLAIN_DRQ, GT_DRQ,
         Part("random-goal", "Random long-term goal", "random-goal", reference=True), FRONTIER),
        ours=OURS.name),
    "table2": TableSpec(
        "table2", f"Table II: our framework on {TABLE2_SPLITS} draws of the train houses", "Split",
        tuple(_split_part(i) for i in range(1, TABLE2_SPLITS + 1)), ours=OURS.name, average_row=True,
        budget=Budget.ABLATION),
    "table3": TableSpec(
        "table3", "Table III: image augmentations", "Augmentation",
        tuple(Part(f"drq_{aug}", label, "drq", (f"drq.augmentation={aug}",)) for aug, label in TABLE3_AUGMENTATIONS)
        + (Part(OURS.name, "Random shift", "drq"),),
        ours=OURS.name, budget=Budget.ABLATION),
    "seeds": TableSpec(
        "seeds", f"Table I's learned rows over {SEEDS_PER_ROW} seeds each (val split)", "Method",
        _seed_rows(OURS) + _seed_rows(SEMEXP) + (FRONTIER,), ours=OURS.name,
        seed_groups=((OURS.label, tuple(p.name for p in _seed_rows(OURS))),
                     (SEMEXP.label, tuple(p.name for p in _seed_rows(SEMEXP)))),
        fixed_rows=(FRONTIER.name,), paper_table="table1"),
}

# SPEC section 5: the paper's numbers (Gibson val), shown beside ours; not targets.
PAPER_NUMBERS: dict[str, list[tuple[str, float, float, float]]] = {
    "table1": [("Random", 0.004, 0.004, 3.893), ("SemExp", 0.579, 0.280, 2.050),
               ("Our framework", 0.637, 0.313, 1.568)],
    "table2": [("Split 1", 0.637, 0.313, 1.568), ("Split 2", 0.638, 0.307, 1.607), ("Split 3", 0.616, 0.301, 1.777),
               ("Split 4", 0.624, 0.300, 1.655), ("Split 5", 0.631, 0.308, 1.665), ("Average", 0.629, 0.305, 1.654)],
    "table3": [("Flip", 0.597, 0.272, 1.845), ("Grayscale", 0.596, 0.284, 1.839), ("Rotate", 0.604, 0.284, 1.706),
               ("Random shift", 0.637, 0.313, 1.568)],
}
