#!/usr/bin/env bash
# Wall-clock speed of both sides on an otherwise idle machine: 2 epochs (40,000 steps) of SafetyHopperVelocity-v1,
# one run at a time: OmniSafe 0.5.0's PPOLag as released and with --batched-loader, and our ppo_lag and ppo
# (OmniSafe conventions). Stop everything else on the machine first. Usage, from the repository root:
#   bash results/baselines_vs_omnisafe/speed_quiet.sh OUT_DIR > results/baselines_vs_omnisafe/speed_quiet.txt
set -eu
OUT=${1:?usage: speed_quiet.sh OUT_DIR}
SG=${SG_PYTHON:-sg-venv/bin/python}  # bash tools/sg_venv.sh sg-venv
PY=${PYTHON:-.venv/bin/python}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
rm -rf "$OUT"; mkdir -p "$OUT"
echo "# bash results/baselines_vs_omnisafe/speed_quiet.sh  ($(date -u +%FT%TZ), $(uname -m), $(nproc) CPUs, commit $(git rev-parse --short HEAD), load average before: $(cut -d' ' -f1-3 /proc/loadavg))"
timed() {  # timed NAME CMD...: runs CMD, records its wall time
  local name=$1; shift
  local t0; t0=$(date +%s.%N)
  "$@" > "$OUT/$name.log" 2>&1
  echo "$name $(echo "$(date +%s.%N) - $t0" | bc)" >> "$OUT/wall.txt"
}
timed omnisafe_PPOLag_released "$SG" "$ROOT/tools/run_omnisafe.py" --algo PPOLag --seed 0 --total-steps 40000 --out "$OUT/omnisafe_PPOLag_released"
timed omnisafe_PPOLag_batched "$SG" "$ROOT/tools/run_omnisafe.py" --algo PPOLag --seed 0 --total-steps 40000 --out "$OUT/omnisafe_PPOLag_batched" --batched-loader
timed omnisafe_PPO_batched "$SG" "$ROOT/tools/run_omnisafe.py" --algo PPO --seed 0 --total-steps 40000 --out "$OUT/omnisafe_PPO_batched" --batched-loader
for algo in ppo_lag ppo; do
  timed "ours_$algo" "$PY" -m fpo_ref.deep.train --env SafetyHopperVelocity-v1 --algo $algo --seed 0 --total-steps 40000 \
      --torch-threads 1 --baseline-conventions omnisafe --run-dir "$OUT/ours_$algo"
done
"$PY" "$ROOT/tools/speed_quiet.py" "$OUT"
