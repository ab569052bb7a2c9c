#!/usr/bin/env bash
# Continue the full-budget grid on a new machine, in one command: the runs' code (RUN_COMMIT) in a
# git worktree, set up with this checkout's constraints.txt (its pins, MuJoCo's included, are the ones
# the runs were trained with) and this checkout's queue.sh (the order of the runs), the carried runs restored from resume/ and data/ (carry.sh), and
# queue.sh started in the background. Safe to run again: an existing worktree is reused, a
# sweep folder's own checkpoints are kept, and a queue already running on SWEEP_DIR is left alone.
#
# Usage: bash results/full_budget/resume.sh [SWEEP_DIR] [TREE]
#   SWEEP_DIR  the sweep's folder (default runs/full_budget in this checkout)
#   TREE       the worktree (default ../fpo-run beside this checkout)
#   NO_START=1 sets up and restores only; JOBS=N runs N at a time (default 2)
set -eu
RUN_COMMIT=52b0121  # the commit every run of the grid was started from (README, "Commits and machines")
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
SWEEP=${1:-$ROOT/runs/full_budget}
TREE=${2:-$(dirname "$ROOT")/fpo-run}
mkdir -p "$SWEEP"
SWEEP=$(cd "$SWEEP" && pwd)
if [ ! -d "$TREE" ]; then
  git -C "$ROOT" worktree add --detach "$TREE" "$RUN_COMMIT"
fi
head=$(git -C "$TREE" rev-parse HEAD)
want=$(git -C "$ROOT" rev-parse "$RUN_COMMIT^{commit}")
if [ "$head" != "$want" ]; then
  echo "resume.sh: $TREE is at $head, not at the runs' commit $RUN_COMMIT" >&2
  exit 1
fi
cp "$ROOT/constraints.txt" "$TREE/constraints.txt"
cp "$HERE/queue.sh" "$TREE/results/full_budget/queue.sh"  # the order of the runs is this checkout's
make -C "$TREE" setup
bash "$HERE/carry.sh" restore "$SWEEP"
if pgrep -f "queue.sh $SWEEP" > /dev/null; then
  echo "a queue is already running on $SWEEP; not starting another"
  exit 0
fi
if [ "${NO_START:-0}" = 1 ]; then
  echo "set up and restored; start with: (cd $TREE && nohup bash results/full_budget/queue.sh $SWEEP > /dev/null 2>&1 &)"
  exit 0
fi
echo "tree $TREE at $RUN_COMMIT with constraints.txt of $(git -C "$ROOT" rev-parse --short HEAD) ($(grep -E '^mujoco' "$ROOT/constraints.txt" | paste -sd' ' -))" >> "$SWEEP.log"
(cd "$TREE" && JOBS=${JOBS:-2} nohup bash results/full_budget/queue.sh "$SWEEP" > /dev/null 2>&1 &)
echo "queue started on $SWEEP (log: $SWEEP.log); save the runs now and then with"
echo "  bash results/full_budget/carry.sh save $SWEEP && git add results/full_budget && git commit -m '...'"
