#!/usr/bin/env bash
# Copy each run's config.json and progress.csv of the full_budget sweep into this folder
# (data/<env>/<run>/) and write the report from them. Usage (from the repository root): bash results/full_budget/collect.sh [SWEEP_DIR]
set -euo pipefail
SRC=${1:-runs/full_budget}
HERE=$(cd "$(dirname "$0")" && pwd)
cd "$HERE/../.."
for cfg in "$SRC"/*/*/config.json; do
  run=$(dirname "$cfg"); rel=${run#"$SRC"/}
  mkdir -p "$HERE/data/$rel"
  cp "$run/config.json" "$run/progress.csv" "$HERE/data/$rel/"
done
[ -f "$SRC.log" ] && cp "$SRC.log" "$HERE/sweep.log"
.venv/bin/python -m fpo_ref.deep.report "$HERE/data" --out "$HERE/report"
.venv/bin/python "$HERE/verdict.py" "$HERE/report/table.csv" > "$HERE/report/verdict.md"
