#!/usr/bin/env bash
# Carry the grid's unfinished runs from one machine to the next through the repository: a 10M-step
# run takes longer than a working session on a 2-core machine, and a new machine starts without
# the last one's files.
#
#   bash results/full_budget/carry.sh save SWEEP_DIR     # SWEEP_DIR's unfinished runs -> resume/
#   bash results/full_budget/carry.sh restore SWEEP_DIR  # resume/ -> SWEEP_DIR (runs it lacks only)
#
# `save` copies, per run that has a checkpoint, checkpoint.pt first and then config.json,
# progress.csv, train.log and snapshots/ into results/full_budget/resume/<env>/<run>/. Checkpoints
# are written atomically and `train --resume` drops progress rows past the checkpoint, so a copy
# taken while the run trains is consistent. Complete runs belong in data/ (collect.sh), so `save`
# removes their folder from resume/. `restore` copies a saved run back only where SWEEP_DIR has no
# checkpoint for it; the queue then resumes it (bit-identical to an uninterrupted run, since the
# checkpoint is taken at an epoch boundary).
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
MODE=${1:?usage: carry.sh save|restore SWEEP_DIR}
SWEEP=${2:?usage: carry.sh save|restore SWEEP_DIR}
STORE=${CARRY_STORE:-$HERE/resume}  # CARRY_STORE: another folder (the tests use one)
PY=${PYTHON:-python3}

# The number of epochs a run's config asks for, and the epoch its checkpoint has finished.
epochs_done() {  # RUN_DIR -> "done total"
  "$PY" - "$1" <<'EOF'
import json, math, sys, csv
from pathlib import Path
run = Path(sys.argv[1])
cfg = json.loads((run / "config.json").read_text())
rows = list(csv.DictReader((run / "progress.csv").open()))
print(len(rows), math.ceil(cfg["run"]["total_steps"] / cfg["run"]["steps_per_epoch"]))
EOF
}

case "$MODE" in
  save)
    for ckpt in "$SWEEP"/*/*/checkpoint.pt; do
      [ -e "$ckpt" ] || continue
      run=$(dirname "$ckpt"); name=$(basename "$(dirname "$run")")/$(basename "$run")
      dest=$STORE/$name
      counts=$(epochs_done "$run") || { echo "carry.sh: cannot read $run's config.json or progress.csv" >&2; exit 1; }
      read -r done total <<< "$counts"
      if [ "$done" -ge "$total" ]; then
        rm -rf "$dest"; echo "complete, not carried: $name"; continue
      fi
      mkdir -p "$dest"
      cp "$ckpt" "$dest/checkpoint.pt.tmp" && mv "$dest/checkpoint.pt.tmp" "$dest/checkpoint.pt"
      cp "$run/config.json" "$run/progress.csv" "$dest/"
      [ -e "$run/train.log" ] && cp "$run/train.log" "$dest/"
      if [ -d "$run/snapshots" ]; then rm -rf "$dest/snapshots"; cp -r "$run/snapshots" "$dest/"; fi
      echo "saved $name (progress rows $done of $total)"
    done
    ;;
  restore)
    [ -d "$STORE" ] || { echo "nothing to restore: no $STORE"; exit 0; }
    for ckpt in "$STORE"/*/*/checkpoint.pt; do
      [ -e "$ckpt" ] || continue
      src=$(dirname "$ckpt"); name=$(basename "$(dirname "$src")")/$(basename "$src")
      run=$SWEEP/$name
      if [ -e "$run/checkpoint.pt" ]; then echo "kept $name: $SWEEP has its own checkpoint"; continue; fi
      mkdir -p "$run"; cp -r "$src"/. "$run/"
      echo "restored $name"
    done
    ;;
  *) echo "carry.sh: MODE must be save or restore, not '$MODE'" >&2; exit 2 ;;
esac
