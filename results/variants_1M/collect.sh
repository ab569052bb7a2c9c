#!/usr/bin/env bash
# The variants_1M sweep's run files into data/, and the report. Usage: bash results/variants_1M/collect.sh [SWEEP_DIR]
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
bash "$HERE/../collect_sweep.sh" "${1:-runs/variants_1M}" "$HERE"
