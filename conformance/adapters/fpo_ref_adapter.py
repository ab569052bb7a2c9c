"""Example adapter: fpo-ref itself, which passes every case.

    python -m fpo_ref.conformance check conformance.adapters.fpo_ref_adapter:adapter

(the same as ``check fpo_ref``). An adapter is any object with functions named as in the
protocol (``fpo_ref/conformance/protocol.py``, docs/conformance.md), called with keyword
arguments: numpy float64 arrays (``array``, ``indicator``), numpy bool arrays, Python floats and
bools. It returns array-likes (numpy, torch, JAX, lists); ``fpi_fixed_point`` returns a mapping.
Provide any subset: what is missing is reported as "not provided". A port to another library
wraps its own functions the same way, for instance::

    import numpy as np
    import my_port

    class Adapter:
        def gae(self, r, v, v_next, terminated, truncated, gamma, lam):
            return my_port.compute_gae(rewards=r, values=v, next_values=v_next,
                                       terminated=terminated, truncated=truncated,
                                       gamma=gamma, lam=lam)

    adapter = Adapter()
"""

from fpo_ref.conformance.builtin import FpoRefAdapter

__all__ = ["adapter"]

adapter = FpoRefAdapter()
