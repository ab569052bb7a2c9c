#!/usr/bin/env bash
# Start or continue the Table 2 grid on this machine, in one command: the runs' code in two git
# worktrees, each set up with its own `make setup` (RUN_COMMIT for the fpo and ppo_lag columns,
# RELEASED_COMMIT for fpo-released), the carried runs restored from resume/ and data/
# (results/full_budget/carry.sh with this folder's stores), and queue.sh started in the background.
# Safe to run again: existing worktrees are reused, a sweep folder's own checkpoints are kept, and a
# queue already running is left alone.
#
# Usage: bash results/table2/resume.sh [SWEEP_DIR] [TREE]
#   SWEEP_DIR  the sweep's folder (default runs/table2 in this checkout)
#   TREE       the RUN_COMMIT worktree (default ../fpo-table2 beside this checkout); the
#              RELEASED_COMMIT one is TREE-released
# Save the runs now and then (and before a machine goes away) with
#   CARRY_STORE=results/table2/resume CARRY_DONE=results/table2/data \
#     bash results/full_budget/carry.sh save SWEEP_DIR && git add results/table2 && git commit -m '...'
set -eu
RUN_COMMIT=c42bb6f       # the commit the fpo and ppo_lag columns start from (README.md, "Commits and machines")
RELEASED_COMMIT=51e0812  # the first commit with the complete release (--variant released): the fpo-released column
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
SWEEP=${1:-$ROOT/runs/table2}
TREE=${2:-$(dirname "$ROOT")/fpo-table2}
mkdir -p "$SWEEP"
SWEEP=$(cd "$SWEEP" && pwd)

tree_at() {  # DIR COMMIT: a worktree of COMMIT at DIR, set up
  local dir=$1 commit=$2 head want
  [ -d "$dir" ] || git -C "$ROOT" worktree add --detach "$dir" "$commit"
  head=$(git -C "$dir" rev-parse HEAD)
  want=$(git -C "$ROOT" rev-parse "$commit^{commit}")
  if [ "$head" != "$want" ]; then
    echo "resume.sh: $dir is at $head, not at $commit" >&2
    exit 1
  fi
  make -C "$dir" setup
}
tree_at "$TREE" "$RUN_COMMIT"
tree_at "$TREE-released" "$RELEASED_COMMIT"
CARRY_STORE="$HERE/resume" CARRY_DONE="$HERE/data" PYTHON="$TREE-released/.venv/bin/python" \
  bash "$ROOT/results/full_budget/carry.sh" restore "$SWEEP"
if pgrep -f "table2/queue.sh $SWEEP" > /dev/null; then
  echo "a queue is already running on $SWEEP; not starting another"
  exit 0
fi
# queue.sh runs from this checkout (the order of the runs is this checkout's), the code from the trees.
nohup bash "$HERE/queue.sh" "$SWEEP" "$TREE" "$TREE-released" > /dev/null 2>&1 &
echo "queue started on $SWEEP (logs: $SWEEP.log, $SWEEP.log.fpo, $SWEEP.log.ppo_lag, $SWEEP.log.fpo-released)"
