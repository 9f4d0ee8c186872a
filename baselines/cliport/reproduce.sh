#!/usr/bin/env bash
# Regenerate the CLIPort checkpoints and leaderboards (leaderboards/cliport/REPRODUCE.md).
# Usage: bash baselines/cliport/reproduce.sh [EPISODES_PER_TASK=100] [TRAIN_STEPS=1200]; EPISODES=2 per task and seed.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
BENCH=${BENCH:-.venv/bin/peria-bench}
N=${1:-100}
STEPS=${2:-1200}
EP=${EPISODES:-2}
DATA=runs/cliport/bb100
mkdir -p runs/cliport leaderboards/cliport/runs
# 1. oracle demonstrations with top-down depth (rgb+depth+segmentation, as the committed data; rgbd works too now)
$BENCH collect --tasks blocks_bowls --episodes "$N" --level train --workers 2 --obs-mode rgb+depth+segmentation --seed 0 --out "$DATA"
# 2. the four variants, one thread each, in parallel
for v in e2e language goal both; do
  $PY -m baselines.cliport.train --variant "$v" --data "$DATA" --out "runs/cliport/ck/$v" --steps "$STEPS" \
    --save-every 200 --val-every 200 --seed 0 --quiet > "runs/cliport/train_$v.log" 2>&1 &
done
wait
for v in e2e language goal both; do
  mkdir -p "checkpoints/cliport/$v"
  cp runs/cliport/ck/$v/{model.safetensors,config.json,loss_curves.png} "checkpoints/cliport/$v/"
  [ -f "runs/cliport/ck/$v/tokenizer.json" ] && cp "runs/cliport/ck/$v/tokenizer.json" "checkpoints/cliport/$v/"
  $PY -m baselines.cliport.offline_eval "checkpoints/cliport/$v" --data "$DATA" --out "leaderboards/cliport/offline_$v.json"
done
# 3. evaluation: 12 tasks x 5 run seeds x EP episodes, level L1 (layouts disjoint from the training seeds)
declare -A PLANNER=([e2e]="" [language]="--planner oracle-language" [goal]="--planner oracle-image" [both]="--planner oracle-both")
for v in e2e language goal both; do
  # shellcheck disable=SC2086
  $BENCH run --agent cliport --checkpoint "checkpoints/cliport/$v" ${PLANNER[$v]} --tasks blocks_bowls --episodes "$EP" \
    --seeds 0,1,2,3,4 --level L1 --out "runs/cliport/eval_$v" --quiet
done
$BENCH run --agent random --tasks blocks_bowls --episodes "$EP" --seeds 0,1,2,3,4 --level L1 --out runs/cliport/eval_random --quiet
args=()
for v in e2e language goal both random; do
  mkdir -p "leaderboards/cliport/runs/$v"
  cp "runs/cliport/eval_$v/results.json" "runs/cliport/eval_$v/episodes.jsonl" "leaderboards/cliport/runs/$v/"
  args+=("leaderboards/cliport/runs/$v/results.json")
done
$BENCH leaderboard "${args[@]}" --out leaderboards/cliport/
