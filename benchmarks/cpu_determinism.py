"""Which CPU-dependent kernels move the floats of training? The first epochs under each setting here.

    python benchmarks/cpu_determinism.py                 # Hopper FPO, 2 Table 1 epochs per setting
    python benchmarks/cpu_determinism.py --epochs 1 --env SafetyPointGoal1-v0

torch picks its kernels by the CPU it runs on: ATen's vectorised loops by the CPU capability it
detects (``ATEN_CPU_CAPABILITY`` overrides it: ``default``, ``avx2``, ``avx512``), and the matrix
products of the CPU build go to MKL, which dispatches on the instruction set too (``MKL_CBWR``
fixes its code path: ``COMPATIBLE``, ``AVX2``, ...; Intel's conditional numerical
reproducibility). fpo-ref's own tanh kernel gives the same bits on every x86-64 path
(``fpo_ref/deep/fast_tanh.py``). Each setting below trains the same run from scratch, one at a time,
and is compared with the run under the machine's own choice (no variable set): ``progress.csv``
(every column but ``time`` and ``sps``) and the checkpoint, exactly, with the wall time of each.

A setting that gives the same bits as the default here *and* names an instruction set every
x86-64 machine of interest has (``ATEN_CPU_CAPABILITY=avx2 MKL_CBWR=AVX2``) is the candidate for
runs that agree across AVX2 and AVX-512 machines: on an AVX2 machine it is what the default does,
on an AVX-512 one it forces the AVX2 code paths. Whether it closes the gap can only be seen by
running this script on both kinds of machine; its output names the CPU and torch's detected
capability.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import torch
from bit_identity import ROOT, checkpoint_difference, csv_difference, train

from fpo_ref.deep.provenance import cpu_model

#: name -> environment variables; "machine" is the reference (nothing set).
SETTINGS = {
    "machine": {},
    "aten-avx2": {"ATEN_CPU_CAPABILITY": "avx2"},
    "aten-default": {"ATEN_CPU_CAPABILITY": "default"},
    "mkl-avx2": {"MKL_CBWR": "AVX2"},
    "mkl-compatible": {"MKL_CBWR": "COMPATIBLE"},
    "avx2-both": {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2"},
}
#: The paper's FPO with every switch explicit (benchmarks/bit_identity.py's case).
FLAGS = ["--algo", "fpo", "--variant", "paper"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1", help="task id (default %(default)s)")
    p.add_argument("--epochs", type=int, default=2, help="Table 1 epochs per run (default %(default)s)")
    p.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    args = p.parse_args()
    names = ["machine", *[s for s in args.settings if s != "machine"]]
    print(f"# cpu determinism: {args.env}, {args.epochs} Table 1 epochs, seed 0; {cpu_model()}, torch "
          f"{torch.__version__}, detected capability {torch.backends.cpu.get_cpu_capability()}", flush=True)
    saved = {k: os.environ.get(k) for k in ("ATEN_CPU_CAPABILITY", "MKL_CBWR")}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            for key in saved:
                os.environ.pop(key, None)
            os.environ.update(SETTINGS[name])
            run = Path(tmp) / name
            wall = train(ROOT, args.env, FLAGS, args.epochs, run)
            if name == "machine":
                verdict = "reference"
            else:
                diff = csv_difference(Path(tmp) / "machine" / "progress.csv", run / "progress.csv") \
                    or checkpoint_difference(Path(tmp) / "machine", run)
                verdict = "bit-identical to the machine's choice" if diff is None else f"DIFFERS: {diff}"
            env = " ".join(f"{k}={v}" for k, v in SETTINGS[name].items()) or "(nothing set)"
            print(f"{name:15s} {env:45s} {verdict}  ({wall:.1f} s)", flush=True)
    for key, value in saved.items():
        if value is not None:
            os.environ[key] = value
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
