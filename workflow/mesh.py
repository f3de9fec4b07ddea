"""blockMesh multi-grading for the one hex block of an entrain case.

Along each axis the mesh has up to five sections, from the domain minimum to
the maximum:

    [cells of max size] [growing towards min] [uniform h] [growing] [max size]

The uniform section is the *refined box*: its nodes sit exactly at
``box_lo + i h``, the integer lattice the IBM library builds its cell lookup
on. Outside it, cell sizes grow geometrically from h (ratio at most
``max_expansion``) until they reach ``max_cell``, then stay at that size.
A periodic axis is uniform over its whole length.

Everything here is pure: numbers in, numbers out; no files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Section",
    "AxisGrading",
    "grade_axis",
    "place_refined_box",
    "growth_cells",
]

# Two lengths closer than this many cell sizes are the same length.
_TOLERANCE_CELLS = 1e-9


@dataclass(frozen=True)
class Section:
    """One blockMesh grading section: ``cells`` cells spanning ``length`` metres.

    ``expansion`` is the size of the last cell over the first, in the +axis
    direction (blockMesh's convention).
    """

    length: float
    cells: int
    expansion: float


@dataclass(frozen=True, eq=False)
class AxisGrading:
    """The sections along one axis of the block, from ``lo`` to ``hi``."""

    lo: float
    hi: float
    sections: tuple[Section, ...]
    uniform_index: int  # which section is the refined box
    cell_sizes: np.ndarray  # every cell, in the +axis direction

    @property
    def cells(self) -> int:
        return sum(section.cells for section in self.sections)

    @property
    def uniform(self) -> Section:
        return self.sections[self.uniform_index]

    def blockmesh_sections(self) -> list[tuple[float, float, float]]:
        """``(length_fraction, cell_fraction, expansion)`` per section."""
        length = self.hi - self.lo
        return [
            (s.length / length, s.cells / self.cells, s.expansion) for s in self.sections
        ]

    def nodes(self) -> np.ndarray:
        """Node coordinates, ``cells + 1`` of them, from ``lo`` to ``hi``."""
        return self.lo + np.concatenate(([0.0], np.cumsum(self.cell_sizes)))


def growth_cells(gap: float, h: float, max_expansion: float, max_cell: float) -> list[float] | None:
    """Cells filling ``gap`` outward from a uniform region of cell size ``h``.

    The k-th cell (k = 1 next to the uniform region) is ``min(h q**k, max_cell)``
    with one ratio ``1 <= q <= max_expansion``, so sizes never shrink, no two
    neighbours (the uniform cell included) differ by more than
    ``max_expansion`` and none exceeds ``max_cell``. The fewest cells that
    fit are used. Returns ``None`` when no such sequence fills ``gap`` exactly
    (a gap shorter than a few cells that is not a whole number of them), and
    ``[]`` for a zero gap.
    """
    if gap <= _TOLERANCE_CELLS * h:
        return []

    def total(n: int, q: float) -> float:
        sizes = h * q ** np.arange(1, n + 1)
        return float(np.minimum(sizes, max_cell).sum())

    n = 1
    while total(n, max_expansion) < gap * (1 - 1e-12):
        n += 1
    if n * h > gap * (1 + 1e-12):
        return None
    low, high = 1.0, max_expansion
    for _ in range(200):
        mid = 0.5 * (low + high)
        if total(n, mid) < gap:
            low = mid
        else:
            high = mid
    q = 0.5 * (low + high)
    return [min(h * q**k, max_cell) for k in range(1, n + 1)]


def _gap_ok(gap: float, h: float, max_expansion: float, max_cell: float) -> bool:
    return growth_cells(gap, h, max_expansion, max_cell) is not None


def place_refined_box(
    lo: float,
    hi: float,
    need_lo: float,
    need_hi: float,
    h: float,
    max_expansion: float,
    max_cell: float,
    anchor: float | None = None,
) -> tuple[float, float]:
    """Where the uniform box goes along one non-periodic axis.

    The box covers ``[need_lo, need_hi]`` with a whole number of cells of size
    ``h``, lies inside ``[lo, hi]``, and leaves on each side a gap that is
    either zero or fillable by :func:`growth_cells`. It starts at ``anchor``
    when given (and possible), else it is centred on the needed interval; a
    gap that cannot be graded is closed by extending the box to the wall.
    Raises ``ValueError`` when no placement exists.
    """
    tol = _TOLERANCE_CELLS * h
    if need_lo < lo - tol or need_hi > hi + tol or need_hi <= need_lo:
        raise ValueError(
            f"the interval [{need_lo:.6g}, {need_hi:.6g}] does not fit in [{lo:.6g}, {hi:.6g}]"
        )
    need_lo, need_hi = max(need_lo, lo), min(need_hi, hi)

    def cells_for(length: float) -> int:
        return max(1, math.ceil(length / h - _TOLERANCE_CELLS))

    def acceptable(box_lo: float, n: int) -> bool:
        box_hi = box_lo + n * h
        if box_lo < lo - tol or box_hi > hi + tol:
            return False
        ok = [_gap_ok(box_lo - lo, h, max_expansion, max_cell),
              _gap_ok(hi - box_hi, h, max_expansion, max_cell)]
        return all(ok)

    def snapped(box_lo: float, n: int) -> tuple[float, float]:
        box_hi = box_lo + n * h
        if abs(box_lo - lo) <= tol:
            box_lo, box_hi = lo, lo + n * h
        if abs(box_hi - hi) <= tol:
            box_lo, box_hi = hi - n * h, hi
        return box_lo, box_hi

    # 1. Anchored or centred, shifted into the domain if needed.
    n = cells_for(need_hi - need_lo)
    if anchor is not None:
        first = anchor
    elif n * h - (need_hi - need_lo) <= tol:  # already whole cells: keep the ends
        first = need_lo
    else:
        first = 0.5 * (need_lo + need_hi) - 0.5 * n * h
    if n * h <= (hi - lo) + tol:
        first = min(max(first, lo), hi - n * h)
        if acceptable(first, n):
            return snapped(first, n)

    # 2. Against the min wall or 3. against the max wall: fewest cells wins.
    options: list[tuple[int, float]] = []
    n_low = cells_for(need_hi - lo)
    while lo + n_low * h <= hi + tol:
        if acceptable(lo, n_low):
            options.append((n_low, lo))
            break
        n_low += 1
    n_high = cells_for(hi - need_lo)
    while hi - n_high * h >= lo - tol:
        if acceptable(hi - n_high * h, n_high):
            options.append((n_high, hi - n_high * h))
            break
        n_high += 1
    if options:
        n, first = min(options)
        return snapped(first, n)

    raise ValueError(
        f"no uniform box of cells {h:.6g} m covering [{need_lo:.6g}, {need_hi:.6g}] "
        f"leaves gradable gaps in [{lo:.6g}, {hi:.6g}]; lengthen the domain or make "
        f"its length a whole number of cells"
    )


def _uniform_axis(lo: float, hi: float, h: float) -> AxisGrading:
    n = round((hi - lo) / h)
    if n < 1 or abs(n * h - (hi - lo)) > 1e-6 * h:
        raise ValueError(
            f"the length {hi - lo:.6g} m holds {(hi - lo) / h:.6g} cells of {h:.6g} m, "
            f"not a whole number"
        )
    sizes = np.full(n, (hi - lo) / n)
    return AxisGrading(lo, hi, (Section(hi - lo, n, 1.0),), 0, sizes)


def _graded_sections(cells: list[float], gap: float, max_cell: float) -> list[Section]:
    """Sections for ``cells`` (outward order) filling ``gap``: growth, then cap."""
    if not cells:
        return []
    growing = [c for c in cells if c < max_cell * (1 - 1e-12)]
    capped = len(cells) - len(growing)
    sections = []
    if growing:
        length = gap if not capped else float(sum(growing))
        sections.append(Section(length, len(growing), growing[-1] / growing[0]))
    if capped:
        sections.append(Section(gap - float(sum(growing)), capped, 1.0))
    return sections


def _reversed(section: Section) -> Section:
    return Section(section.length, section.cells, 1.0 / section.expansion)


def grade_axis(
    lo: float,
    hi: float,
    box_lo: float,
    box_hi: float,
    h: float,
    max_expansion: float,
    max_cell: float,
    periodic: bool = False,
) -> AxisGrading:
    """The grading of one axis: uniform ``h`` on ``[box_lo, box_hi]``, graded outside.

    ``box_hi - box_lo`` must be a whole number of cells and both gaps must be
    gradable (use :func:`place_refined_box` to get such a box). A periodic axis
    is uniform over ``[lo, hi]`` and ignores the box. Raises ``ValueError``.
    """
    if periodic:
        return _uniform_axis(lo, hi, h)
    uniform = _uniform_axis(box_lo, box_hi, h)
    gap_lo, gap_hi = box_lo - lo, hi - box_hi
    below = growth_cells(gap_lo, h, max_expansion, max_cell)
    above = growth_cells(gap_hi, h, max_expansion, max_cell)
    if below is None or above is None:
        raise ValueError(
            f"a gap of {gap_lo if below is None else gap_hi:.6g} m beside the uniform box "
            f"cannot be graded from {h:.6g} m cells"
        )
    lower = [_reversed(s) for s in reversed(_graded_sections(below, gap_lo, max_cell))]
    upper = _graded_sections(above, gap_hi, max_cell)
    sections = (*lower, uniform.sections[0], *upper)
    sizes = np.concatenate((below[::-1], uniform.cell_sizes, above))
    # Scale each graded side so that the sizes sum to its gap exactly.
    if below:
        sizes[: len(below)] *= gap_lo / sum(below)
    if above:
        sizes[len(sizes) - len(above):] *= gap_hi / sum(above)
    return AxisGrading(lo, hi, sections, len(lower), sizes)
