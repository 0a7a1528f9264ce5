#!/bin/bash
# Goal-denoising settings for the learned segmenter, chosen on TRAIN houses only (issue 10):
# the frontier agent with learned perception on the first episode of each of the 25 train
# houses, one run per setting fixed before any run; the README's choice is the best success
# (SPL breaks ties). Regenerate from the repository root: bash results/perception/tracker/run.sh
set -euo pipefail
O="${OBJNAV:-.venv/bin/objnav}"
OUT=results/perception/tracker
COMMON=(--agent frontier --split train --episodes-per-scene 1 --workers "${WORKERS:-2}" --quiet perception.kind=learned)
"$O" eval "${COMMON[@]}" --out $OUT/count planner.target_evidence=count
"$O" eval "${COMMON[@]}" --out $OUT/logodds-2.5-2 planner.target_evidence=log-odds planner.target_accept_log_odds=2.5 planner.target_min_viewpoints=2 planner.target_miss_log_odds=0.5
"$O" eval "${COMMON[@]}" --out $OUT/logodds-4-3 planner.target_evidence=log-odds planner.target_accept_log_odds=4.0 planner.target_min_viewpoints=3 planner.target_miss_log_odds=1.0
"$O" eval "${COMMON[@]}" --out $OUT/logodds-6-4 planner.target_evidence=log-odds planner.target_accept_log_odds=6.0 planner.target_min_viewpoints=4 planner.target_miss_log_odds=1.0
"$O" compare --outcomes --label count --label "log-odds 2.5, 2 views, miss 0.5" --label "log-odds 4, 3 views, miss 1" --label "log-odds 6, 4 views, miss 1" $OUT/count $OUT/logodds-2.5-2 $OUT/logodds-4-3 $OUT/logodds-6-4 > $OUT/table.md
