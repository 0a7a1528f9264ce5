#!/bin/bash
# The stop rule's margin for the learned segmenter, measured on TRAIN houses only (issue 10):
# the frontier agent with learned perception on the first 2 episodes of each of the 25 train
# houses (50 paired episodes), planner.stop_margin_m = 0.1 (the default of every v2 table,
# set with ground truth), 0.25, 0.4 and 0.55: the agent STOPs at success_distance_m minus the
# margin from the nearest mapped target cell. The tables keep 0.1; this says what the
# stop rule is worth. Regenerate from the repository root: bash results/perception/stop_margin/run.sh
set -euo pipefail
O="${OBJNAV:-.venv/bin/objnav}"
OUT=results/perception/stop_margin
COMMON=(--agent frontier --split train --episodes-per-scene 2 --workers "${WORKERS:-2}" --quiet perception.kind=learned)
for m in 0.1 0.25 0.4 0.55; do
  "$O" eval "${COMMON[@]}" --out $OUT/margin-$m planner.stop_margin_m=$m
done
"$O" compare --outcomes --differences --label "margin 0.1 m (default)" --label "margin 0.25 m" --label "margin 0.4 m" \
  --label "margin 0.55 m" $OUT/margin-0.1 $OUT/margin-0.25 $OUT/margin-0.4 $OUT/margin-0.55 > $OUT/table.md
