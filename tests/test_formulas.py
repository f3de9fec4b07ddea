"""The formulas written in both languages give the example values of tests/data/formulas.csv (the C++ library's
unit tests read the same rows: openfoam_case/src/entrainIBM/tests/testFormulas.C)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workflow.scene.derived import _markers
from workflow.scene.models import IBMSpec

ROWS = [line.split(",") for line in (Path(__file__).parent / "data" / "formulas.csv").read_text().splitlines()
        if line and not line.startswith("#")]


@pytest.mark.parametrize("row", [r for r in ROWS if r[0] == "markers"], ids=lambda r: "-".join(r[1:4]))
def test_the_marker_count_is_the_libraries(row):
    radius, cell, retraction, expected = float(row[1]), float(row[2]), float(row[3]), int(row[4])
    assert _markers(np.array([2 * radius]), cell, retraction)[0] == expected


@pytest.mark.parametrize("row", [r for r in ROWS if r[0] == "kernel"], ids=lambda r: r[1])
def test_the_kernel_half_width_is_the_libraries(row):
    assert IBMSpec(kernel=row[1]).kernel_half_width == float(row[2])


def test_the_file_holds_both_formulas():
    assert {r[0] for r in ROWS} == {"markers", "kernel"} and len(ROWS) == 8
