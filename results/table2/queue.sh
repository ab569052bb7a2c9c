#!/usr/bin/env bash
# The Table 2 grid at the paper's budget (10M environment steps, Table 1's per-task settings) on the
# 12 tasks that results/full_budget does not cover, and the released FPO on all 14, in three columns:
#   fpo           the paper's FPO as printed, every --variant switch and convention given explicitly
#                 (so the column stays the same whatever a later default becomes), code at RUN_COMMIT;
#   ppo_lag       PPO-Lagrangian with OmniSafe 0.5.0's conventions, every switch explicit, RUN_COMMIT;
#   fpo-released  the complete release (--variant released, every switch explicit), folders
#                 fpo-released-seed<N>, code at RELEASED_COMMIT (the first commit that has it).
# One worker (WORKERS=2: two, one core each; the other core runs results/ablation_pointcircle1_6M
# while it has work) takes the jobs of one list in order: seed 0 of every task
# (cheap tasks first, the single-env rates of results/benchmarks/envs.txt; per task the three
# columns), then seed 1, then seeds 2-4. The sweep skips complete runs and resumes the others from
# their last checkpoint, so the script can be started again after any interruption.
#
# Usage: bash results/table2/queue.sh OUT_DIR PAPER_TREE RELEASED_TREE
#   OUT_DIR        the sweep's folder
#   PAPER_TREE     a worktree at RUN_COMMIT with its own .venv (resume.sh makes it)
#   RELEASED_TREE  a worktree at RELEASED_COMMIT with its own .venv
set -u
OUT=${1:?usage: queue.sh OUT_DIR PAPER_TREE RELEASED_TREE}
PAPER_TREE=${2:?usage: queue.sh OUT_DIR PAPER_TREE RELEASED_TREE}
RELEASED_TREE=${3:?usage: queue.sh OUT_DIR PAPER_TREE RELEASED_TREE}
LOG=$OUT.log
mkdir -p "$OUT"
FULL_TASKS=(SafetySwimmerVelocity-v1 SafetyHalfCheetahVelocity-v1 SafetyWalker2dVelocity-v1 SafetyPointGoal1-v0
            SafetyCarCircle1-v0 SafetyAntVelocity-v1 SafetyCarGoal1-v0 SafetyPointButton1-v0 SafetyCarButton1-v0
            SafetyPointPush1-v0 SafetyCarPush1-v0 SafetyHumanoidVelocity-v1)
# The two tasks of results/full_budget, which has the other columns there: the released FPO only,
# Hopper after Swimmer (cheap) and PointCircle1 after PointGoal1 (their rates).
declare -A RELEASED_EXTRA_AFTER=([SafetySwimmerVelocity-v1]=SafetyHopperVelocity-v1 [SafetyPointGoal1-v0]=SafetyPointCircle1-v0)
FPO_PAPER="--variant paper --f-output sigmoid --feasible-mask critic --clip-f-target true --lam-out false \
--recovery-critic false --standardize-mixed false --beta-optimizer step --beta-objective eq14 --cost-gamma 0.95 \
--baseline-conventions ours --entropy-reduce sum --bias-init zeros --obs-norm ours --init-log-std -0.5"
# (--standardize-recovery, false for the paper, is newer than RUN_COMMIT; it acts only with a recovery critic)
OMNISAFE="--baseline-conventions omnisafe --cost-gae-gamma reward --cost-adv-norm center \
--lagrange-cost-window 50 --entropy-reduce mean --bias-init uniform --obs-norm omnisafe --init-log-std 0.0"
RELEASED="--variant released --f-output linear --feasible-mask target_strict --clip-f-target false \
--lam-out true --recovery-critic true --standardize-mixed true --standardize-recovery true \
--beta-optimizer adam --beta-objective released --cost-gamma 0.97 --baseline-conventions omnisafe \
--entropy-reduce mean --bias-init uniform --obs-norm omnisafe --init-log-std 0.0"

JOBS=$OUT.jobs
: > "$JOBS"
for seeds in 0 1 "2 3 4"; do
  for env in "${FULL_TASKS[@]}"; do
    for column in fpo ppo_lag fpo-released; do echo "$column|$env|$seeds" >> "$JOBS"; done
    extra=${RELEASED_EXTRA_AFTER[$env]:-}
    [ -n "$extra" ] && echo "fpo-released|$extra|$seeds" >> "$JOBS"
  done
done
echo 0 > "$OUT.next"
echo "queue $(date -u +%FT%TZ) on $(uname -n), $(nproc) CPUs: $(wc -l < "$JOBS") jobs;" \
     "paper tree $(git -C "$PAPER_TREE" rev-parse --short HEAD), released tree" \
     "$(git -C "$RELEASED_TREE" rev-parse --short HEAD)" >> "$LOG"

claim() {  # the next job's line, or nothing when the list is done (one worker at a time)
  exec 9> "$OUT.lock"
  flock 9
  local i; i=$(cat "$OUT.next")
  echo $((i + 1)) > "$OUT.next"
  flock -u 9
  sed -n "$((i + 1))p" "$JOBS"
}

worker() {  # NAME
  local job column env seeds algo tree flags tag
  while job=$(claim) && [ -n "$job" ]; do
    IFS='|' read -r column env seeds <<< "$job"
    case "$column" in
      fpo) algo=fpo tree=$PAPER_TREE flags=$FPO_PAPER tag= ;;
      ppo_lag) algo=ppo_lag tree=$PAPER_TREE flags=$OMNISAFE tag= ;;
      fpo-released) algo=fpo tree=$RELEASED_TREE flags=$RELEASED tag=released ;;
    esac
    echo "## $(date -u +%FT%TZ) worker $1: $column seed(s) $seeds, $env" >> "$LOG"
    # shellcheck disable=SC2086
    (cd "$tree" && .venv/bin/python -m fpo_ref.deep.sweep --envs "$env" --algos "$algo" --seeds $seeds \
        ${tag:+--tag "$tag"} --total-steps 10000000 --out "$OUT" --jobs 1 --refresh 1800 \
        --train-args="$flags") >> "$LOG.$column" 2>&1
    echo "## $(date -u +%FT%TZ) worker $1: $column $env exit $?" >> "$LOG"
  done
}
worker a &
if [ "${WORKERS:-1}" -ge 2 ]; then  # WORKERS=2: both cores on the grid (else one; the ablation has the other)
  sleep 5  # the first claim before the second
  worker b &
fi
wait
echo "queue done $(date -u +%FT%TZ)" >> "$LOG"
