#!/usr/bin/env bash
# The OmniSafe side of the comparison, one run at a time: PPOLag seeds 0-2 and PPO seeds 0-1,
# interleaved so that both algorithms have a seed early. Usage: bash queue_omnisafe.sh OUT_DIR
set -u
OUT=${1:-runs/omnisafe}
PY=${SG_PYTHON:-sg-venv/bin/python}  # bash tools/sg_venv.sh sg-venv
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$OUT"
for job in "PPOLag 0" "PPO 0" "PPOLag 1" "PPO 1" "PPOLag 2"; do
  set -- $job
  if ls "$OUT/$1-{SafetyHopperVelocity-v1}"/seed-00$2-*/wall.json >/dev/null 2>&1; then continue; fi
  echo "$(date -u +%FT%TZ) start $1 seed $2"
  "$PY" "$ROOT/tools/run_omnisafe.py" --algo "$1" --seed "$2" --out "$OUT" --batched-loader \
    > "$OUT/$1-seed$2.log" 2>&1
  echo "$(date -u +%FT%TZ) end $1 seed $2 rc $?"
done
