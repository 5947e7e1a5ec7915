"""Test-wide settings.

Hypothesis profiles, chosen by ``HEXOTICA_HYPOTHESIS_PROFILE``:

- ``ci`` (default): derandomized, so every run tries the same examples; no example database.
- ``fuzz``: many more examples, randomized, for a long local hunt
  (``HEXOTICA_HYPOTHESIS_PROFILE=fuzz pytest tests/proto``).
- ``dev``: hypothesis' own defaults, randomized, with its example database.
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=100,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "fuzz",
    max_examples=20_000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None)
settings.load_profile(os.environ.get("HEXOTICA_HYPOTHESIS_PROFILE", "ci"))
