#!/usr/bin/env bash
# Copy each run's config.json, progress.csv and train.log tail of the variants_1M sweep into this folder
# (data/<env>/<run>/) and write the report from them. Usage: bash results/variants_1M/collect.sh [SWEEP_DIR]
set -euo pipefail
SRC=${1:-/work/sweeps/variants_1M}
HERE=$(cd "$(dirname "$0")" && pwd)
cd "$HERE/../.."
for cfg in "$SRC"/*/*/config.json; do
  run=$(dirname "$cfg"); rel=${run#"$SRC"/}
  mkdir -p "$HERE/data/$rel"
  cp "$run/config.json" "$run/progress.csv" "$HERE/data/$rel/"
done
[ -f "$SRC.log" ] && cp "$SRC.log" "$HERE/sweep.log"
.venv/bin/python -m fpo_ref.deep.report "$HERE/data" --out "$HERE/report"
