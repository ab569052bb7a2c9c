#!/usr/bin/env bash
# The full_budget sweep's run files into data/, the report, and report/verdict.md against Table 2.
# Usage: bash results/full_budget/collect.sh [SWEEP_DIR]
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
bash "$HERE/../collect_sweep.sh" "${1:-runs/full_budget}" "$HERE"
cd "$HERE/../.."
.venv/bin/python -m fpo_ref.analysis verdict results/full_budget/report/table.csv --out results/full_budget/report/verdict.md
