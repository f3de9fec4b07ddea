"""blockMesh multi-grading of one axis (unit tier: pure functions)."""

from __future__ import annotations

import numpy as np
import pytest

from workflow.mesh import grade_axis, growth_cells, place_refined_box

H = 0.01 / 12  # 12 cells per 10 mm diameter
R_MAX = 1.2
C_MAX = 0.02  # 2 diameters


def blockmesh_nodes(lo: float, hi: float, sections: list[tuple[float, float, float]], cells: int) -> np.ndarray:
    """Node positions as blockMesh's lineDivide places them from (length, cells, expansion) fractions.

    Written independently of workflow.mesh: a section with expansion E over n
    cells has sizes in geometric progression of ratio E**(1/(n-1)).
    """
    length = hi - lo
    total_fraction = sum(s[0] for s in sections)
    nodes = [lo]
    start = lo
    for length_fraction, cell_fraction, expansion in sections:
        n = int(round(cell_fraction * cells))
        span = length * length_fraction / total_fraction
        if n == 1 or expansion == 1.0:
            sizes = np.full(n, span / n)
        else:
            ratio = expansion ** (1.0 / (n - 1))
            sizes = ratio ** np.arange(n)
            sizes *= span / sizes.sum()
        nodes.extend(start + np.cumsum(sizes))
        start += span
    return np.array(nodes)


# --------------------------------------------------------------------------- growth


@pytest.mark.parametrize("gap_cells", [1.0, 1.1, 2.3, 3.5, 10.0, 45.0, 69.0, 129.0, 400.0])
def test_growth_fills_the_gap_within_bounds(gap_cells):
    gap = gap_cells * H
    cells = growth_cells(gap, H, R_MAX, C_MAX)
    assert cells is not None
    sizes = np.array([H, *cells])
    assert sum(cells) == pytest.approx(gap, rel=1e-10)
    ratios = sizes[1:] / sizes[:-1]
    assert np.all(ratios >= 1 - 1e-12), "sizes never shrink away from the box"
    assert np.all(ratios <= R_MAX + 1e-12)
    assert max(cells) <= C_MAX * (1 + 1e-12)


def test_growth_caps_at_max_cell_then_stays_uniform():
    cells = growth_cells(400 * H, H, R_MAX, C_MAX)
    capped = [c for c in cells if c >= C_MAX * (1 - 1e-12)]
    assert len(capped) >= 5
    assert cells[-len(capped):] == pytest.approx([C_MAX] * len(capped))


def test_growth_of_zero_gap_is_empty():
    assert growth_cells(0.0, H, R_MAX, C_MAX) == []


@pytest.mark.parametrize("gap_cells", [0.5, 1.5, 2.8])
def test_short_gaps_that_cannot_be_graded(gap_cells):
    # one cell fits [h, 1.2 h], two [2 h, 2.64 h], three or more anything >= 3 h
    assert growth_cells(gap_cells * H, H, R_MAX, C_MAX) is None


def test_growth_uses_the_fewest_cells():
    # 6 (1.2^n - 1) = 69 -> n = 13.85 -> 14 cells
    assert len(growth_cells(69 * H, H, R_MAX, C_MAX)) == 14


# --------------------------------------------------------------------------- one axis


def graded_x():
    # the x axis of fixed-sphere-re20: domain -5 D .. 12 D, box +-1.25 D
    return grade_axis(-0.05, 0.12, -0.0125, 0.0125, H, R_MAX, C_MAX)


def test_axis_sums_to_the_domain_length():
    axis = graded_x()
    assert axis.cell_sizes.sum() == pytest.approx(0.17, rel=1e-12)
    assert sum(s.length for s in axis.sections) == pytest.approx(0.17, rel=1e-12)
    assert axis.nodes()[0] == -0.05 and axis.nodes()[-1] == pytest.approx(0.12, abs=1e-15)
    assert len(axis.cell_sizes) == axis.cells == 60


def test_uniform_section_nodes_are_exactly_on_the_lattice():
    axis = graded_x()
    nodes = axis.nodes()
    first = sum(s.cells for s in axis.sections[: axis.uniform_index])
    n = axis.uniform.cells
    assert n == 30
    lattice = -0.0125 + H * np.arange(n + 1)
    np.testing.assert_allclose(nodes[first: first + n + 1], lattice, rtol=0, atol=1e-15)


def test_cell_sizes_monotone_away_from_the_box():
    axis = graded_x()
    sizes = axis.cell_sizes
    first = sum(s.cells for s in axis.sections[: axis.uniform_index])
    last = first + axis.uniform.cells
    below, inside, above = sizes[:first], sizes[first:last], sizes[last:]
    assert np.all(np.diff(below) <= 1e-18), "shrinking towards the box"
    np.testing.assert_allclose(inside, H, rtol=1e-12)
    assert np.all(np.diff(above) >= -1e-18), "growing away from the box"
    ratios = sizes[1:] / sizes[:-1]
    assert np.all(ratios <= R_MAX + 1e-9) and np.all(1 / ratios <= R_MAX + 1e-9)
    assert sizes.max() <= C_MAX * (1 + 1e-12)


def test_blockmesh_sections_describe_the_same_cells():
    for axis in (graded_x(), grade_axis(-0.2, 0.9, -0.0125, 0.0125, H, R_MAX, C_MAX)):
        sections = axis.blockmesh_sections()
        assert sum(s[0] for s in sections) == pytest.approx(1.0)
        assert sum(s[1] for s in sections) == pytest.approx(1.0)
        expected = blockmesh_nodes(axis.lo, axis.hi, sections, axis.cells)
        np.testing.assert_allclose(axis.nodes(), expected, rtol=0, atol=1e-12)


def test_capped_axis_has_a_uniform_far_section():
    axis = grade_axis(-0.2, 0.9, -0.0125, 0.0125, H, R_MAX, C_MAX)
    assert axis.sections[0].expansion == 1.0 and axis.sections[-1].expansion == 1.0
    assert axis.sections[0].length / axis.sections[0].cells == pytest.approx(C_MAX)


def test_box_against_a_wall_has_no_section_there():
    axis = grade_axis(0.0, 0.05, 0.0, 0.02, H * 1.5, R_MAX, C_MAX)  # 0.02 / 1.25e-3 = 16 cells
    assert axis.uniform_index == 0
    assert axis.nodes()[0] == 0.0


def test_periodic_axis_is_uniform():
    axis = grade_axis(0.0, 0.06, 0.01, 0.02, 1.25e-3, R_MAX, C_MAX, periodic=True)
    assert axis.cells == 48 and len(axis.sections) == 1
    np.testing.assert_allclose(axis.cell_sizes, 1.25e-3)


def test_periodic_axis_needs_whole_cells():
    with pytest.raises(ValueError, match="not a whole number"):
        grade_axis(0.0, 0.061, 0.01, 0.02, 1.25e-3, R_MAX, C_MAX, periodic=True)


def test_ungradable_gap_is_refused():
    with pytest.raises(ValueError, match="cannot be graded"):
        grade_axis(0.0, 0.1, 1.5 * H, 1.5 * H + 30 * H, H, R_MAX, C_MAX)


# --------------------------------------------------------------------------- placing the box


def test_box_is_centred_and_whole_cells():
    lo, hi = place_refined_box(-0.05, 0.12, -0.0121, 0.0125, H, R_MAX, C_MAX)
    cells = (hi - lo) / H
    assert cells == pytest.approx(round(cells), abs=1e-9)
    assert lo <= -0.0121 and hi >= 0.0125
    assert (lo + hi) / 2 == pytest.approx((-0.0121 + 0.0125) / 2)


def test_box_keeps_its_anchor():
    lo, hi = place_refined_box(-0.05, 0.12, -0.0121, 0.0125, H, R_MAX, C_MAX, anchor=-0.0121)
    assert lo == -0.0121
    assert round((hi - lo) / H) == 30


def test_box_too_close_to_a_wall_moves_onto_it():
    # need starts 1.5 cells above the wall: that gap cannot be graded
    lo, hi = place_refined_box(0.0, 0.1, 1.5 * H, 1.5 * H + 20 * H, H, R_MAX, C_MAX)
    assert lo == 0.0
    assert hi >= 1.5 * H + 20 * H
    grade_axis(0.0, 0.1, lo, hi, H, R_MAX, C_MAX)  # and it grades


def test_box_that_cannot_fit_is_refused():
    with pytest.raises(ValueError, match="does not fit"):
        place_refined_box(0.0, 0.01, -0.001, 0.005, H, R_MAX, C_MAX)


def test_domain_too_tight_on_both_sides_is_refused():
    # 10.5 cells long; the box needs 9.9 of them: every placement leaves a sliver
    with pytest.raises(ValueError, match="no uniform box"):
        place_refined_box(0.0, 10.5 * H, 0.3 * H, 10.2 * H, H, R_MAX, C_MAX)
