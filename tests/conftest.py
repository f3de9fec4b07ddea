"""Shared test configuration: the hypothesis budgets of the fuzz suite, and the CLI fixtures.

``HYPOTHESIS_PROFILE=ci`` (the default, what ``make test`` runs) keeps every
property to a bounded number of examples and no deadline surprises;
``HYPOTHESIS_PROFILE=long`` is the benchmark budget (``benchmarks/fuzz.py``).
Both derandomise nothing: ``long`` explores new examples each run, ``ci``
uses a fixed seed so that CI is repeatable.
"""

from __future__ import annotations

import os

import pytest
from click.testing import CliRunner
from fakes.cli import stand_in_coupler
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


@pytest.fixture
def runner() -> CliRunner:
    """click's runner for ``workflow.cli.cli``."""
    return CliRunner()


@pytest.fixture
def fake_coupler(monkeypatch):
    """``workflow.coupler`` stood in (tests/fakes/cli.py): the CLI's checks without a run."""
    return stand_in_coupler(monkeypatch)
