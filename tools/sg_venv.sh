#!/usr/bin/env bash
# A scratch venv (default ./sg-venv) with the released safety-gymnasium 1.0.0 and omnisafe 0.5.0, for
# side-by-side checks outside the package (never a dependency of fpo-ref): the Safety-Gymnasium
# fidelity fixtures (the recording scripts in tests/fixtures/sg_fidelity/) and the OmniSafe comparison
# (results/baselines_vs_omnisafe/). Both wheels are installed without their dependencies, then the
# versions they were released against (MuJoCo 2.3.3, Gymnasium 0.28.1, NumPy 1.23.5), and the
# dataclass defaults of safety-gymnasium's asset files are patched so that it imports on Python 3.11
# (a mutable default there is an error from Python 3.11 on).
#
# Usage: bash tools/sg_venv.sh [DIR]     (safe to run again: an importable venv is kept)
set -e
V=${1:-sg-venv}
if [ -x "$V/bin/python" ] && "$V/bin/python" -c "import safety_gymnasium, omnisafe" 2>/dev/null; then
  exit 0
fi
rm -rf "$V"
python3 -m venv "$V"
dl=$(mktemp -d)
"$V/bin/pip" -q install torch==2.13.0
"$V/bin/pip" -q download --no-deps -d "$dl" safety-gymnasium==1.0.0 omnisafe==0.5.0
"$V/bin/pip" -q install --no-deps "$dl"/safety_gymnasium-1.0.0-py3-none-any.whl "$dl"/omnisafe-0.5.0-py3-none-any.whl
printf "numpy==1.23.5\ntorch==2.13.0\npygame==2.1.3\nmujoco==2.3.3\ngymnasium==0.28.1\n" > "$dl/c.txt"
"$V/bin/pip" -q install -c "$dl/c.txt" "gymnasium==0.28.1" "gymnasium-robotics==1.2.2" "mujoco==2.3.3" \
  "pygame==2.1.3" "xmltodict>=0.13.0" "pyyaml>=6.0" "imageio>=2.27.0" "tensorboard>=2.8.0" \
  "wandb>=0.13.0" "moviepy>=1.0.0" "typing-extensions>=4.0.0" "typer[all]>=0.7.0" "seaborn>=0.12.2" \
  "pandas==2.0.3" "matplotlib>=3.7.1" "gdown>=4.6.0"
sg=$("$V/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/safety_gymnasium
for f in $(grep -rl "np.array = COLOR\[" "$sg/assets"); do
  sed -i -E "s/(color: np.array = )COLOR\[('[a-z_]+')\]/\1field(default_factory=lambda: COLOR[\2].copy())/" "$f"
  sed -i -E "s/^from dataclasses import dataclass$/from dataclasses import dataclass, field/" "$f"
done
"$V/bin/python" -c "import safety_gymnasium, omnisafe; print('sg-venv ready')"
