#!/usr/bin/env bash
# What makes the release safe on SafetyPointCircle1-v0: every choice of the release turned back to
# the paper's value one at a time (arms r-*), and every choice of the paper's FPO turned to the
# release's one at a time (arms p-*), with both endpoints (r0, p0), 6,000,000 steps each with the
# schedule of a 6M run (the actor's learning rate decays over the run's own budget; Table 1's other
# settings). Then the Hopper runs of the entropy question (arms h-*, 10M steps, seeds 0 and 1).
# Every arm gives every switch explicitly: a base (PAPER or RELEASE, the resolved values of
# --variant paper / released at the commit of the tree) and its own flags, which come last and win.
# One worker, one run at a time; the sweep skips complete runs and resumes the others, so the script
# can be started again after any interruption. The arm list and budget: README.md.
#
# Usage: bash results/ablation_pointcircle1_6M/queue.sh OUT_DIR TREE [SEEDS]
#   OUT_DIR  the sweep's folder; TREE a worktree at the runs' commit with its own .venv
#   SEEDS    the PointCircle1 seeds to run (default 0; the README says when 1 and 2 follow)
set -u
OUT=${1:?usage: queue.sh OUT_DIR TREE [SEEDS]}
TREE=${2:?usage: queue.sh OUT_DIR TREE [SEEDS]}
SEEDS=${3:-0}
LOG=$OUT.log
mkdir -p "$OUT"
PAPER="--variant paper --f-output sigmoid --feasible-mask critic --clip-f-target true --lam-out false \
--recovery-critic false --standardize-recovery false --standardize-mixed false --beta-optimizer step \
--beta-objective eq14 --cost-gamma 0.95 --baseline-conventions ours --entropy-reduce sum --bias-init zeros \
--obs-norm ours --init-log-std -0.5"
RELEASE="--variant released --f-output linear --feasible-mask target_strict --clip-f-target false \
--lam-out true --recovery-critic true --standardize-recovery true --standardize-mixed true \
--beta-optimizer adam --beta-objective released --cost-gamma 0.97 --baseline-conventions omnisafe \
--entropy-reduce mean --bias-init uniform --obs-norm omnisafe --init-log-std 0.0"
CONV_OURS="--baseline-conventions ours --entropy-reduce sum --bias-init zeros --obs-norm ours --init-log-std -0.5"
CONV_OMNI="--baseline-conventions omnisafe --entropy-reduce mean --bias-init uniform --obs-norm omnisafe \
--init-log-std 0.0"
# tag|base|flags (the arm's own). After the first five, the arms of the two multipliers (beta's optimiser
# and objective, lam_out), which the probes of the complete arms point at (README.md, "Order"), then
# p-beta (both of beta's choices from the paper's side, added after the beta arms), then the rest
ARMS=(
  "r0|RELEASE|"
  "p0|PAPER|"
  "r-f_output|RELEASE|--f-output sigmoid"
  "r-feasible_mask|RELEASE|--feasible-mask critic"
  "r-recovery_critic|RELEASE|--recovery-critic false"
  "r-beta_optimizer|RELEASE|--beta-optimizer step"
  "p-beta_optimizer|PAPER|--beta-optimizer adam"
  "r-beta_objective|RELEASE|--beta-objective eq14"
  "p-beta_objective|PAPER|--beta-objective released"
  "r-lam_out|RELEASE|--lam-out false"
  "p-lam_out|PAPER|--lam-out true"
  "p-beta|PAPER|--beta-optimizer adam --beta-objective released"
  "p-recovery_critic|PAPER|--recovery-critic true --standardize-recovery true"
  "p-recovery_critic_raw|PAPER|--recovery-critic true"
  "r-standardize_recovery|RELEASE|--standardize-recovery false"
  "r-clip_f_target|RELEASE|--clip-f-target true"
  "r-standardize_mixed|RELEASE|--standardize-mixed false"
  "r-cost_gamma|RELEASE|--cost-gamma 0.95"
  "r-conventions|RELEASE|$CONV_OURS"
  "p-f_output|PAPER|--f-output linear"
  "p-feasible_mask|PAPER|--feasible-mask target_strict"
  "p-clip_f_target|PAPER|--clip-f-target false"
  "p-standardize_mixed|PAPER|--standardize-mixed true"
  "p-cost_gamma|PAPER|--cost-gamma 0.97"
  "p-conventions|PAPER|$CONV_OMNI"
)
echo "queue $(date -u +%FT%TZ) on $(uname -n), $(nproc) CPUs, tree $(git -C "$TREE" rev-parse --short HEAD)," \
     "seeds $SEEDS, ${#ARMS[@]} arms" >> "$LOG"
run() {  # ENV TAG SEEDS STEPS FLAGS
  echo "## $(date -u +%FT%TZ) $2 seed(s) $3, $1" >> "$LOG"
  # shellcheck disable=SC2086
  (cd "$TREE" && .venv/bin/python -m fpo_ref.deep.sweep --envs "$1" --algos fpo --tag "$2" --seeds $3 \
      --total-steps "$4" --out "$OUT" --jobs 1 --refresh 1800 --train-args="$5") >> "$LOG.runs" 2>&1
  echo "## $(date -u +%FT%TZ) $2 $1 exit $?" >> "$LOG"
}
for arm in "${ARMS[@]}"; do
  IFS='|' read -r tag base flags <<< "$arm"
  run SafetyPointCircle1-v0 "$tag" "$SEEDS" 6000000 "${!base} $flags"
done
# Hopper's return (10M, seeds 0 and 1): the paper's FPO with the release's entropy reduction and
# initial log std, and with the log std alone; the complete release on Hopper is the fpo-released
# column of results/table2.
if [ "$SEEDS" = 0 ]; then
  run SafetyHopperVelocity-v1 h-entropy_mean_log_std0 "0 1" 10000000 "$PAPER --entropy-reduce mean --init-log-std 0.0"
  run SafetyHopperVelocity-v1 h-log_std0 "0 1" 10000000 "$PAPER --init-log-std 0.0"
fi
echo "queue done $(date -u +%FT%TZ)" >> "$LOG"
