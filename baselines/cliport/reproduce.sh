#!/usr/bin/env bash
# Regenerate the CLIPort checkpoints and leaderboards (leaderboards/cliport/REPRODUCE.md).
# Usage: [SUITE=blocks_bowls|letters|vima] bash baselines/cliport/reproduce.sh [EPISODES_PER_TASK=100] [TRAIN_STEPS=1200]
#        EPISODES=2 per task and seed.  One CLIPort actor per suite (domain), as in the paper.
#        The committed boards: blocks_bowls 100 1200, letters 30 1000 and vima 60 1200, all EPISODES=2.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
BENCH=${BENCH:-.venv/bin/peria-bench}
N=${1:-100}
STEPS=${2:-1200}
EP=${EPISODES:-2}
SUITE=${SUITE:-blocks_bowls}
if [ "$SUITE" = blocks_bowls ]; then
  DATA=runs/cliport/bb$N; RUNS=runs/cliport; CK=checkpoints/cliport; LB=leaderboards/cliport
else
  DATA=runs/cliport/$SUITE$N; RUNS=runs/cliport/$SUITE; CK=checkpoints/cliport/$SUITE; LB=leaderboards/cliport/$SUITE
fi
mkdir -p "$RUNS" "$LB/runs"
# 1. oracle demonstrations with top-down depth (rgb+depth+segmentation, as the committed data; rgbd works too now)
$BENCH collect --tasks "$SUITE" --episodes "$N" --level train --workers 2 --obs-mode rgb+depth+segmentation --seed 0 --out "$DATA"
# 2. the four variants, one thread each, in parallel
for v in e2e language goal both; do
  $PY -m baselines.cliport.train --variant "$v" --data "$DATA" --out "$RUNS/ck/$v" --steps "$STEPS" \
    --save-every 200 --val-every 200 --seed 0 --quiet > "$RUNS/train_$v.log" 2>&1 &
done
wait
for v in e2e language goal both; do
  mkdir -p "$CK/$v"
  cp "$RUNS"/ck/$v/{model.safetensors,config.json,loss_curves.png} "$CK/$v/"
  [ -f "$RUNS/ck/$v/tokenizer.json" ] && cp "$RUNS/ck/$v/tokenizer.json" "$CK/$v/"
  $PY -m baselines.cliport.offline_eval "$CK/$v" --data "$DATA" --out "$LB/offline_$v.json"
done
# 3. evaluation: every task of the suite x 5 run seeds x EP episodes, level L1 (layouts disjoint from the training seeds)
declare -A PLANNER=([e2e]="" [language]="--planner oracle-language" [goal]="--planner oracle-image" [both]="--planner oracle-both")
for v in e2e language goal both; do
  # shellcheck disable=SC2086
  $BENCH run --agent cliport --checkpoint "$CK/$v" ${PLANNER[$v]} --tasks "$SUITE" --episodes "$EP" \
    --seeds 0,1,2,3,4 --level L1 --out "$RUNS/eval_$v" --workers 2 --quiet
done
$BENCH run --agent random --tasks "$SUITE" --episodes "$EP" --seeds 0,1,2,3,4 --level L1 --out "$RUNS/eval_random" --workers 2 --quiet
args=()
for v in e2e language goal both random; do
  mkdir -p "$LB/runs/$v"
  cp "$RUNS/eval_$v/results.json" "$RUNS/eval_$v/episodes.jsonl" "$LB/runs/$v/"
  args+=("$LB/runs/$v/results.json")
done
$BENCH leaderboard "${args[@]}" --out "$LB/"
