"""Shared test configuration: the hypothesis budgets of the fuzz suite.

``HYPOTHESIS_PROFILE=ci`` (the default, what ``make test`` runs) keeps every
property to a bounded number of examples and no deadline surprises;
``HYPOTHESIS_PROFILE=long`` is the benchmark budget (``benchmarks/fuzz.py``).
Both derandomise nothing: ``long`` explores new examples each run, ``ci``
uses a fixed seed so that CI is repeatable.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "long",
    max_examples=3000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
if os.environ.get("HYPOTHESIS_MAX_EXAMPLES"):  # benchmarks/fuzz.py --examples N
    settings.register_profile(
        "override", settings(settings.default, max_examples=int(os.environ["HYPOTHESIS_MAX_EXAMPLES"]))
    )
    settings.load_profile("override")
