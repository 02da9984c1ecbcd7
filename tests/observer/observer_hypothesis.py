"""Hypothesis settings shared by the observer property tests.

Deterministic under CI (``CI=true``), modest everywhere. Kept per package rather than as a
global profile in a conftest, which would change every other package's hypothesis tests.
Fixtures used with them are pure factories, hence the function-scoped-fixture check is off.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck
from hypothesis import settings as hsettings

HYPOTHESIS = hsettings(
    derandomize=os.environ.get("CI", "").lower() in {"1", "true"},
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
