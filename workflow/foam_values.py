"""OpenFOAM's dimensioned values for the case files, built by foamlib when a case is written.

foamlib is imported here at the first call, not with the modules that render
the case: it imports asyncio and rich (a tenth of a second of the half second
``entrain check`` spends importing), which the scene checks do not need.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["dimensioned", "dimensions"]


def dimensions(exponents: Mapping[str, int]) -> Any:
    """foamlib's dimension set of these exponents (``{"length": 1, "time": -1}``: a velocity)."""
    from foamlib import DimensionSet  # deferred: see the module's docstring

    return DimensionSet(**exponents)


def dimensioned(value: float, exponents: Mapping[str, int], name: str) -> Any:
    """foamlib's dimensioned scalar ``name`` of ``value`` in these dimensions."""
    from foamlib import Dimensioned  # deferred: see the module's docstring

    return Dimensioned(value, dimensions(exponents), name)
