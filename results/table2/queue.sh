#!/usr/bin/env bash
# The Table 2 grid at the paper's budget (10M environment steps, Table 1's per-task settings) on the
# 12 tasks that results/full_budget does not cover, two lanes side by side (one run each, one core
# each): lane `fpo` runs the paper's FPO as printed, every --variant switch given explicitly (so the
# column stays the same whatever a later default becomes); lane `ppo_lag` runs PPO-Lagrangian with
# OmniSafe 0.5.0's conventions, every switch explicit. Seed 0 of every task first, cheap tasks first
# (the single-env rates of results/benchmarks/envs.txt), then seed 1, then seeds 2-4. The
# fpo-released column (the complete release) is a third lane, added once `--variant released` takes
# the release's OmniSafe conventions. The sweep skips complete runs and resumes the others from
# their last checkpoint, so the script can be started again after any interruption.
#
# Usage: bash results/table2/queue.sh [OUT_DIR] [PYTHON]
#   OUT_DIR  the sweep's folder (default runs/table2); PYTHON the interpreter (default .venv/bin/python)
set -u
HERE=$(cd "$(dirname "$0")" && pwd)
cd "$HERE/../.."
OUT=${1:-runs/table2}
PY=${2:-.venv/bin/python}
LOG=$OUT.log
mkdir -p "$(dirname "$OUT")"
TASKS=(SafetySwimmerVelocity-v1 SafetyHalfCheetahVelocity-v1 SafetyWalker2dVelocity-v1 SafetyPointGoal1-v0
       SafetyCarCircle1-v0 SafetyAntVelocity-v1 SafetyCarGoal1-v0 SafetyPointButton1-v0 SafetyCarButton1-v0
       SafetyPointPush1-v0 SafetyCarPush1-v0 SafetyHumanoidVelocity-v1)
FPO_PAPER="--variant paper --f-output sigmoid --feasible-mask critic --clip-f-target true --lam-out false \
--recovery-critic false --standardize-mixed false --beta-optimizer step --beta-objective eq14 --cost-gamma 0.95"
OMNISAFE="--baseline-conventions omnisafe --cost-gae-gamma reward --cost-adv-norm center \
--lagrange-cost-window 50 --entropy-reduce mean --bias-init uniform --obs-norm omnisafe --init-log-std 0.0"
echo "commit $(git rev-parse HEAD 2>/dev/null || echo unknown) $(date -u +%FT%TZ) on $(uname -n), $(nproc) CPUs" >> "$LOG"

lane() {  # ALGO FLAGS: every seed of every task, one run at a time
  local algo=$1 flags=$2
  for seeds in 0 1 "2 3 4"; do
    for env in "${TASKS[@]}"; do
      echo "## $(date -u +%FT%TZ) $algo seed(s) $seeds, $env" >> "$LOG"
      # shellcheck disable=SC2086
      "$PY" -m fpo_ref.deep.sweep --envs "$env" --algos "$algo" --seeds $seeds --total-steps 10000000 \
          --out "$OUT" --jobs 1 --refresh 1800 --train-args="$flags" >> "$LOG.$algo" 2>&1
      echo "## $(date -u +%FT%TZ) $algo $env exit $?" >> "$LOG"
    done
  done
}
lane fpo "$FPO_PAPER" &
lane ppo_lag "$OMNISAFE" &
wait
