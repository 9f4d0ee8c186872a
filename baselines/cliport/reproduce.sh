#!/usr/bin/env bash
# Regenerate the CLIPort checkpoints and leaderboards (docs/cliport.md): data, 4 variants, evaluation.
# Usage: bash baselines/cliport/reproduce.sh [EPISODES_PER_TASK] [TRAIN_STEPS]
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
BENCH=${BENCH:-.venv/bin/peria-bench}
N=${1:-100}
STEPS=${2:-3000}
DATA=runs/cliport/bb100
# 1. oracle demonstrations with top-down depth ("rgbd" gives no depth in this env version)
$BENCH collect --tasks blocks_bowls --episodes "$N" --level train --workers 2 --obs-mode rgb+depth+segmentation --seed 0 --out "$DATA"
# 2. the four variants (one thread each, in parallel)
for v in e2e language goal both; do
  $PY -m baselines.cliport.train --variant "$v" --data "$DATA" --out "checkpoints/cliport/$v" --steps "$STEPS" --seed 0 --quiet \
    > "runs/cliport/train_$v.log" 2>&1 &
done
wait
rm -rf checkpoints/cliport/*/train_state  # keep only the small final checkpoints
# 3. evaluation: Blocks&Bowls, 5 run seeds, level L1 (layouts disjoint from the training seeds)
EP=${EPISODES:-1}
$BENCH run --agent cliport --checkpoint checkpoints/cliport/e2e --tasks blocks_bowls --episodes "$EP" --seeds 0,1,2,3,4 --level L1 --out runs/cliport/eval_e2e --quiet
$BENCH run --agent cliport --checkpoint checkpoints/cliport/language --planner oracle-language --tasks blocks_bowls --episodes "$EP" --seeds 0,1,2,3,4 --level L1 --out runs/cliport/eval_language --quiet
$BENCH run --agent cliport --checkpoint checkpoints/cliport/goal --planner oracle-image --tasks blocks_bowls --episodes "$EP" --seeds 0,1,2,3,4 --level L1 --out runs/cliport/eval_goal --quiet
$BENCH run --agent cliport --checkpoint checkpoints/cliport/both --planner oracle-both --tasks blocks_bowls --episodes "$EP" --seeds 0,1,2,3,4 --level L1 --out runs/cliport/eval_both --quiet
$BENCH leaderboard runs/cliport/eval_e2e runs/cliport/eval_language runs/cliport/eval_goal runs/cliport/eval_both --out leaderboards/cliport
