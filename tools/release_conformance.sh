#!/usr/bin/env bash
# The authors' released FPO code (the OmniSafe fork syx11237744/FPO-Algorithm, commit 187f5ca) on the
# conformance suite's whole-update cases. Never a dependency of fpo-ref: the user clones the release,
# this builds the scratch venv of OmniSafe 0.5.0's dependencies (tools/sg_venv.sh) and runs
# tools/release_conformance.py there with the release's omnisafe package first on the path.
#
# Usage: bash tools/release_conformance.sh RELEASE_CHECKOUT [VENV] [OUT]
#   RELEASE_CHECKOUT  git clone of the release, checked out at 187f5ca (the folder holding omnisafe/)
#   VENV              the scratch venv (default ./sg-venv, built when missing)
#   OUT               report folder (default results/release_conformance)
set -e
RELEASE=${1:?usage: bash tools/release_conformance.sh RELEASE_CHECKOUT [VENV] [OUT]}
V=${2:-sg-venv}
OUT=${3:-results/release_conformance}
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/tools/sg_venv.sh" "$V"
FPO_RELEASE=$(cd "$RELEASE" && pwd) PYTHONPATH="$here" "$V/bin/python" -W ignore "$here/tools/release_conformance.py" --out "$OUT"
