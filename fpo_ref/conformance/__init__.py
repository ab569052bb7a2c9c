"""A conformance suite for FPO implementations: language-neutral vectors and a checker.

Other implementations of FPO (ports to OmniSafe, JAX, C++, the authors' code) check their
functions against fpo-ref's without installing or reading it:

* ``fpo_ref/conformance/vectors/v3/`` (package data, beside the frozen ``v1/`` and ``v2/``) holds
  one JSON file of cases per function (inputs, exact expected outputs as rationals beside round-trip
  float64 values, a tolerance, the paper reference and a description), the JSON Schema of the
  files and a manifest with a sha256 per file;
* ``python -m fpo_ref.conformance check ADAPTER`` calls an *adapter* (any object with functions
  named as in :mod:`fpo_ref.conformance.protocol`) on every case and prints a table per function;
  ``check fpo_ref`` checks fpo-ref itself, ``--random N`` adds fresh random cases compared
  against fpo-ref (Hypothesis, the ``conformance`` extra), ``--json`` prints a report for CI,
  ``--results FILE`` compares outputs that another program wrote, ``--vectors v1`` checks
  against a frozen suite (``v1``, ``v2``), ``--pipeline`` checks only the whole-update functions
  (one FPO epoch, :data:`~fpo_ref.conformance.protocol.PIPELINE`) with a table per output;
* ``python -m fpo_ref.conformance export [DIR]`` regenerates the vectors from exact rational
  computations (:mod:`~fpo_ref.conformance.exact_core`, :mod:`~fpo_ref.conformance.exact_tabular`,
  :mod:`~fpo_ref.conformance.exact_pipeline`)
  that are independent of the float64 code of ``fpo_ref.core`` and ``fpo_ref.tabular``.

See ``docs/conformance.md`` for the protocol, the case groups, the tolerances and the conventions
that the cases pin down.
"""

from fpo_ref.conformance.checker import AdapterError, Report, VectorsError, check, load_adapter, load_vectors
from fpo_ref.conformance.protocol import CORE, PIPELINE, PROTOCOL, TABULAR, Function

__all__ = [
    "CORE",
    "PIPELINE",
    "PROTOCOL",
    "TABULAR",
    "AdapterError",
    "Function",
    "Report",
    "VectorsError",
    "check",
    "load_adapter",
    "load_vectors",
]
