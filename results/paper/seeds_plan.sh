#!/usr/bin/env bash
# The seeds table's parts on one machine, one at a time, in the README's order ("Seeds per
# row: the plan"): drq_seed1, semexp_seed1, drq_seed2, ... A finished part is skipped, a
# stopped one resumes from its last.pt, so rerunning this after an interruption goes on
# where it stopped; a trained one whose last.pt is gone is evaluated from its policy.pt.
# Commit each finished run's results/paper/training/<run> (policy.pt included) and each
# row's results/paper/evals/<row>-<frames>f as it lands. Argument: a checkout (a frozen worktree)
# whose src/ is imported instead of this one's, so the code cannot change under a run.
#
#   bash results/paper/seeds_plan.sh /work/frozen5 > seeds.log 2>&1 &
#   bash results/paper/seeds_plan.sh /work/frozen5 semexp_seed3   # start with that part
#
# To stop it without losing the training round in progress: `kill -TERM -- -<its process
# group>`. The checkout's trainer finishes the round, saves last.pt and exits (objnav.train.stop,
# from f6d3800 on; an older checkout stops at once), an evaluation keeps its finished episodes,
# and this script ends with it, so no next part starts.
set -euo pipefail
src="${1:?usage: seeds_plan.sh FROZEN_CHECKOUT}/src"
[ -d "$src/objnav" ] || { echo "$src/objnav: not an objnav checkout" >&2; exit 2; }
cd "$(git rev-parse --show-toplevel)"
seeds=$(PYTHONPATH="$src" .venv/bin/python -c "from objnav.experiments.specs import SEEDS_PER_ROW; print(SEEDS_PER_ROW)")
# First the part named as the second argument, else the first DrQ part whose run is not
# trained yet (no last.pt, kept policy.pt or finished evaluation of its budget), else the first
# SemExp one, while the sitting is young: a run stopped by the machine's end starts again where
# runs/ is gone (a new machine), an evaluation never does (its episodes and the run's policy.pt
# are committed). DrQ goes first because its training is the longest (1-3.3 h by machine),
# and a SemExp run (0.9-2.7 h) or an evaluation fits in what is left of a sitting. Earlier
# parts' evaluations follow in the loop.
# (objnav.experiments.status.first_untrained, tested; this checkout's, which only reads.)
first=${2:-$(.venv/bin/python -c "
from objnav.experiments.status import first_untrained, table_status
print(first_untrained(table_status('seeds', 'cpu', 'results/paper'), ('drq', 'semexp')) or '')")}
if [ -n "$first" ]; then
  PYTHONPATH="$src" .venv/bin/python -m objnav.cli experiment seeds --profile cpu --out results/paper \
    --part "$first" --quiet
fi
for seed in $(seq 1 $((seeds - 1))); do
  for row in drq semexp; do
    PYTHONPATH="$src" .venv/bin/python -m objnav.cli experiment seeds --profile cpu --out results/paper \
      --part "${row}_seed${seed}" --quiet
  done
done
PYTHONPATH="$src" .venv/bin/python -m objnav.cli experiment seeds --profile cpu --out results/paper --quiet
