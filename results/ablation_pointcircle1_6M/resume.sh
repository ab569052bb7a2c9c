#!/usr/bin/env bash
# Start or continue the ablation on this machine: a worktree at RUN_COMMIT with its own `make setup`
# (shared with the Table 2 grid's fpo-released column, which runs the same commit), the carried runs
# restored from resume/ and data/, and queue.sh started in the background on one core. Safe to run
# again: an existing worktree is reused, the sweep folder's own checkpoints are kept, and a queue
# already running is left alone.
#
# Usage: bash results/ablation_pointcircle1_6M/resume.sh [SWEEP_DIR] [TREE] [SEEDS]
#   SWEEP_DIR  default runs/ablation_pc1 in this checkout; TREE default ../fpo-table2-released
#   SEEDS      the PointCircle1 seeds (default 0)
set -eu
RUN_COMMIT=51e0812  # the first commit with the complete release
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
SWEEP=${1:-$ROOT/runs/ablation_pc1}
TREE=${2:-$(dirname "$ROOT")/fpo-table2-released}
SEEDS=${3:-0}
mkdir -p "$SWEEP"
SWEEP=$(cd "$SWEEP" && pwd)
[ -d "$TREE" ] || git -C "$ROOT" worktree add --detach "$TREE" "$RUN_COMMIT"
if [ "$(git -C "$TREE" rev-parse HEAD)" != "$(git -C "$ROOT" rev-parse "$RUN_COMMIT^{commit}")" ]; then
  echo "resume.sh: $TREE is not at $RUN_COMMIT" >&2
  exit 1
fi
make -C "$TREE" setup
CARRY_STORE="$HERE/resume" CARRY_DONE="$HERE/data" PYTHON="$TREE/.venv/bin/python" \
  bash "$ROOT/results/full_budget/carry.sh" restore "$SWEEP"
if pgrep -f "ablation_pointcircle1_6M/queue.sh $SWEEP" > /dev/null; then
  echo "a queue is already running on $SWEEP; not starting another"
  exit 0
fi
nohup bash "$HERE/queue.sh" "$SWEEP" "$TREE" "$SEEDS" > /dev/null 2>&1 &
echo "queue started on $SWEEP (logs: $SWEEP.log, $SWEEP.log.runs)"
