#!/usr/bin/env bash
# Copy each run's config.json and progress.csv of a sweep folder into DEST/data/<env>/<run>/, the
# sweep's log into DEST/sweep.log, and write DEST/report/ from them.
# Usage: bash results/collect_sweep.sh SWEEP_DIR DEST_DIR
set -euo pipefail
SRC=$(cd "${1:?usage: collect_sweep.sh SWEEP_DIR DEST_DIR}" && pwd)
DEST=$(cd "${2:?usage: collect_sweep.sh SWEEP_DIR DEST_DIR}" && pwd)
cd "$(dirname "$0")/.."
for cfg in "$SRC"/*/*/config.json; do
  run=$(dirname "$cfg"); rel=${run#"$SRC"/}
  mkdir -p "$DEST/data/$rel"
  cp "$run/config.json" "$run/progress.csv" "$DEST/data/$rel/"
done
if [ -f "$SRC.log" ]; then cp "$SRC.log" "$DEST/sweep.log"; fi
# repository-relative paths, so that the report's README names no machine's folders
REL=$(realpath --relative-to="$PWD" "$DEST")
.venv/bin/python -m fpo_ref.deep.report "$REL/data" --out "$REL/report"
