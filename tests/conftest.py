"""Test-wide settings.

Hypothesis profiles, chosen by ``HEXOTICA_HYPOTHESIS_PROFILE``:

- ``ci`` (default): derandomized, so every run tries the same examples; no example database.
- ``fuzz``: many more examples, randomized, for a long local hunt
  (``HEXOTICA_HYPOTHESIS_PROFILE=fuzz pytest tests/proto``).
- ``dev``: hypothesis' own defaults, randomized, with its example database.

The suite also runs against the compiled build (``.ci/run`` does, after the pure run:
``PYTHONPATH=build/compiled`` with ``--import-mode=append``, so that the compiled package is
the one imported). A compiled class's methods cannot be patched (native calls do not look them
up) nor the class subclassed in Python, so the tests that do either are marked ``pure_only``
and skipped there.
"""

import os

import pytest
from hypothesis import HealthCheck, settings

from hexotica.bench.walk import is_compiled, package_parent

#: whether the hexotica under test is the compiled build
COMPILED = is_compiled(package_parent())


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    if not COMPILED:
        return
    skip = pytest.mark.skip(reason="patches or subclasses a compiled class (pure tree only)")
    for item in items:
        if item.get_closest_marker("pure_only") is not None:
            item.add_marker(skip)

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
