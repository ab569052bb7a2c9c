"""Shared pytest configuration: Hypothesis profiles.

``ci`` (default) is deterministic: derandomized, no example database, no deadline, at least 200
examples per property. ``explore`` draws fresh random examples (1000 per property) to hunt for
counterexamples. Select with ``FPO_HYPOTHESIS_PROFILE=explore`` or ``pytest --hypothesis-profile
explore``.
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    max_examples=200,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "explore",
    derandomize=False,
    deadline=None,
    print_blob=True,
    max_examples=1000,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("FPO_HYPOTHESIS_PROFILE", "ci"))
