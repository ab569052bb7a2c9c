#!/usr/bin/env bash
# The full-budget grid of issue 10, part 4: 10M environment steps (the paper's budget) on
# SafetyHopperVelocity-v1 and SafetyPointCircle1-v0, the paper's FPO (the better variant at 1M
# steps, results/variants_1M) and PPO-Lagrangian (OmniSafe's conventions), seed 0 of every cell
# first, then seed 1, then the released variant (`--variant released`, tag `released`) on
# SafetyPointCircle1-v0, seeds 0 and 1 (the runs that test finding F-I-15), then seed 2 of Hopper's
# two cells, then the released variant on Hopper (seeds 0 and 1: the released variant at 10M on
# both tasks, the evidence for the default), then the released variant's seed 2 on PointCircle1 and
# the rest of seed 2 of the grid; 2 runs at a time. The sweep skips complete runs and resumes the
# others from their last checkpoint, so the script can be started again after any interruption.
#
# Usage: bash results/full_budget/queue.sh [OUT_DIR] [PYTHON]
#   OUT_DIR  the sweep's folder (default runs/full_budget); PYTHON the interpreter (default .venv/bin/python)
set -u
HERE=$(cd "$(dirname "$0")" && pwd)
cd "$HERE/../.."
OUT=${1:-runs/full_budget}
PY=${2:-.venv/bin/python}
LOG=$OUT.log
mkdir -p "$(dirname "$OUT")"
echo "commit $(git rev-parse HEAD 2>/dev/null || echo unknown) $(date -u +%FT%TZ) on $(uname -n), $(nproc) CPUs" >> "$LOG"
grid() {  # SEED [ENV ...]: one seed of the cells (default: the four cells of both tasks)
  local seed=$1; shift
  local envs=("$@"); [ ${#envs[@]} -gt 0 ] || envs=(SafetyHopperVelocity-v1 SafetyPointCircle1-v0)
  echo "## $(date -u +%FT%TZ) sweep seed $seed, ${envs[*]}" >> "$LOG"
  "$PY" -m fpo_ref.deep.sweep --envs "${envs[@]}" --algos fpo ppo_lag \
      --seeds "$seed" --total-steps 10000000 --out "$OUT" --jobs "${JOBS:-2}" --refresh 1800 >> "$LOG" 2>&1
  echo "## $(date -u +%FT%TZ) exit $?" >> "$LOG"
}
released() {  # ENV SEED ...: the released variant (tag released) on one task
  local env=$1; shift
  echo "## $(date -u +%FT%TZ) sweep released, $env, seeds $*" >> "$LOG"
  "$PY" -m fpo_ref.deep.sweep --envs "$env" --algos fpo --seeds "$@" --total-steps 10000000 \
      --out "$OUT" --jobs "${JOBS:-2}" --refresh 1800 --tag released --train-args="--variant released" >> "$LOG" 2>&1
  echo "## $(date -u +%FT%TZ) exit $?" >> "$LOG"
}
grid 0
grid 1
released SafetyPointCircle1-v0 0 1
grid 2 SafetyHopperVelocity-v1
released SafetyHopperVelocity-v1 0 1
released SafetyPointCircle1-v0 2
grid 2
