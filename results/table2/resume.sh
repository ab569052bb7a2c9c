#!/usr/bin/env bash
# Start or continue the Table 2 grid on this machine, in one command: the runs' code (RUN_COMMIT, the
# commit every run of the grid starts from) in a git worktree set up with its own `make setup`, the
# carried runs restored from resume/ and data/ (results/full_budget/carry.sh with this folder's
# stores), and queue.sh started in the background. Safe to run again: an existing worktree is
# reused, a sweep folder's own checkpoints are kept, and a queue already running is left alone.
#
# Usage: bash results/table2/resume.sh [SWEEP_DIR] [TREE]
#   SWEEP_DIR  the sweep's folder (default runs/table2 in this checkout)
#   TREE       the worktree (default ../fpo-table2 beside this checkout)
# Save the runs now and then (and before a machine goes away) with
#   CARRY_STORE=results/table2/resume CARRY_DONE=results/table2/data \
#     bash results/full_budget/carry.sh save SWEEP_DIR && git add results/table2 && git commit -m '...'
set -eu
RUN_COMMIT=c42bb6f  # the commit every run of the grid starts from (README.md, "Commits and machines")
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
SWEEP=${1:-$ROOT/runs/table2}
TREE=${2:-$(dirname "$ROOT")/fpo-table2}
mkdir -p "$SWEEP"
SWEEP=$(cd "$SWEEP" && pwd)
[ -d "$TREE" ] || git -C "$ROOT" worktree add --detach "$TREE" "$RUN_COMMIT"
head=$(git -C "$TREE" rev-parse HEAD)
want=$(git -C "$ROOT" rev-parse "$RUN_COMMIT^{commit}")
if [ "$head" != "$want" ]; then
  echo "resume.sh: $TREE is at $head, not at the runs' commit $RUN_COMMIT" >&2
  exit 1
fi
mkdir -p "$TREE/results/table2"
cp "$HERE/queue.sh" "$TREE/results/table2/queue.sh"  # the order of the runs is this checkout's
make -C "$TREE" setup
CARRY_STORE="$HERE/resume" CARRY_DONE="$HERE/data" PYTHON="$TREE/.venv/bin/python" \
  bash "$ROOT/results/full_budget/carry.sh" restore "$SWEEP"
if pgrep -f "table2/queue.sh $SWEEP" > /dev/null; then
  echo "a queue is already running on $SWEEP; not starting another"
  exit 0
fi
(cd "$TREE" && nohup bash results/table2/queue.sh "$SWEEP" > /dev/null 2>&1 &)
echo "queue started on $SWEEP (logs: $SWEEP.log, $SWEEP.log.fpo, $SWEEP.log.ppo_lag)"
