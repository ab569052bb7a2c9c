#!/usr/bin/env bash
# Carry the grid's unfinished runs from one machine to the next through the repository: a 10M-step
# run takes longer than a working session on a 2-core machine, and a new machine starts without
# the last one's files.
#
#   bash results/full_budget/carry.sh save SWEEP_DIR     # unfinished runs -> resume/, complete -> data/
#   bash results/full_budget/carry.sh restore SWEEP_DIR  # resume/ and data/ -> SWEEP_DIR (runs it lacks only)
#
# `save` copies, per run that has a checkpoint, checkpoint.pt first and then config.json, provenance.json,
# progress.csv, train.log and snapshots/ into results/full_budget/resume/<env>/<run>/. Checkpoints
# are written atomically and `train --resume` drops progress rows past the checkpoint, so a copy
# taken while the run trains is consistent. A complete run leaves resume/: `save` puts its final
# checkpoint.pt, config.json, provenance.json and progress.csv into data/<env>/<run>/ (beside
# collect.sh's copies), and its snapshots/ (the F_phi snapshots, 25-80 kB each) only with
# CARRY_SNAPSHOTS=1, for a run whose snapshots a committed probe reads (results/README.md),
# which keeps the trained policy and lets the next machine's sweep see the run as complete instead of
# training it again. `restore` copies a run back, from resume/ (unfinished) and from data/ (complete,
# where data/ has its checkpoint), only where SWEEP_DIR has no checkpoint for it; the queue then
# resumes the unfinished ones (bit-identical to an uninterrupted run on the same machine, since the
# checkpoint is taken at an epoch boundary) and skips the complete ones.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
MODE=${1:?usage: carry.sh save|restore SWEEP_DIR}
SWEEP=${2:?usage: carry.sh save|restore SWEEP_DIR}
STORE=${CARRY_STORE:-$HERE/resume}  # CARRY_STORE: another folder (the tests use one)
DONE=${CARRY_DONE:-$HERE/data}      # CARRY_DONE: where complete runs' final checkpoints go
PY=${PYTHON:-$HERE/../../.venv/bin/python}  # PYTHON: an interpreter with fpo_ref installed
KEEP_SNAPSHOTS=${CARRY_SNAPSHOTS:-0}  # CARRY_SNAPSHOTS=1: a complete run's snapshots/ go to data/ too

# "done total": the run's progress rows and the epochs its config asks for, by the report's rule
# (fpo_ref.deep.report.load_run), the one collect.sh applies when it counts a run complete.
epochs_done() {  # RUN_DIR
  "$PY" -c 'import sys; from pathlib import Path; from fpo_ref.deep.report import load_run
r = load_run(Path(sys.argv[1])); print(len(r.env_steps), r.planned_epochs)' "$1"
}

# A complete run's config.json in data/ names its folder as <env>/<run> (relative to the sweep
# folder), not the machine path it trained at; nothing reads run.run_dir of a complete run (a sweep
# ignores the field, train --resume replaces it), and the line keeps its place in the file.
relative_run_dir() {  # CONFIG_JSON ENV/RUN
  "$PY" -c 'import json, sys; from pathlib import Path
p, name = Path(sys.argv[1]), sys.argv[2]
text = p.read_text(encoding="utf-8")
if "run_dir" not in json.loads(text)["run"]:
    sys.exit(0)
old = json.dumps(json.loads(text)["run"]["run_dir"])
new = text.replace(f"\"run_dir\": {old}", f"\"run_dir\": {json.dumps(name)}", 1)
assert json.loads(new)["run"]["run_dir"] == name, p
p.write_text(new, encoding="utf-8")' "$1" "$2"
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
        final=$DONE/$name; mkdir -p "$final"
        cp "$ckpt" "$final/checkpoint.pt.tmp" && mv "$final/checkpoint.pt.tmp" "$final/checkpoint.pt"
        cp "$run/config.json" "$run/progress.csv" "$final/"
        relative_run_dir "$final/config.json" "$name"
        [ -e "$run/provenance.json" ] && cp "$run/provenance.json" "$final/"
        if [ "$KEEP_SNAPSHOTS" = 1 ] && [ -d "$run/snapshots" ]; then
          rm -rf "$final/snapshots"; cp -r "$run/snapshots" "$final/"
        fi
        rm -rf "$dest"; echo "complete: $name, final checkpoint kept in $DONE"; continue
      fi
      mkdir -p "$dest"
      cp "$ckpt" "$dest/checkpoint.pt.tmp" && mv "$dest/checkpoint.pt.tmp" "$dest/checkpoint.pt"
      cp "$run/config.json" "$run/progress.csv" "$dest/"
      [ -e "$run/provenance.json" ] && cp "$run/provenance.json" "$dest/"
      [ -e "$run/train.log" ] && cp "$run/train.log" "$dest/"
      if [ -d "$run/snapshots" ]; then rm -rf "$dest/snapshots"; cp -r "$run/snapshots" "$dest/"; fi
      echo "saved $name (progress rows $done of $total)"
    done
    ;;
  restore)
    [ -d "$STORE" ] || [ -d "$DONE" ] || { echo "nothing to restore: no $STORE or $DONE"; exit 0; }
    for ckpt in "$DONE"/*/*/checkpoint.pt "$STORE"/*/*/checkpoint.pt; do  # a complete run wins
      [ -e "$ckpt" ] || continue
      src=$(dirname "$ckpt"); name=$(basename "$(dirname "$src")")/$(basename "$src")
      run=$SWEEP/$name
      if [ -e "$run/checkpoint.pt" ]; then echo "kept $name: $SWEEP has its own checkpoint"; continue; fi
      mkdir -p "$run"; cp -r "$src"/. "$run/"
      case "$ckpt" in "$DONE"/*) echo "restored $name (complete)" ;; *) echo "restored $name" ;; esac
    done
    ;;
  *) echo "carry.sh: MODE must be save or restore, not '$MODE'" >&2; exit 2 ;;
esac
