"""blockMesh multi-grading for the one hex block of an entrain case.

Along each axis the mesh has up to five sections, from the domain minimum to
the maximum:

    [cells of max size] [growing towards min] [uniform h] [growing] [max size]

The uniform section is the *refined box*: its nodes sit exactly at
``box_lo + i h``, the integer lattice the IBM library builds its cell lookup
on. Outside it, cell sizes grow geometrically from h (ratio at most
``max_expansion``) until they reach ``max_cell``, then stay at that size.
A periodic axis is uniform over its whole length.

Everything here is pure: numbers in, numbers out; no files. The work does not
grow with the number of cells: counts and lengths of the graded sections come
in closed form (geometric series) beyond a few thousand cells, and the
per-cell sizes (:attr:`AxisGrading.cell_sizes`, :meth:`AxisGrading.nodes`) are
computed only when asked for, so that a mesh can be judged by its cell count
before anything proportional to it is allocated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = [
    "Section",
    "AxisGrading",
    "grade_axis",
    "place_refined_box",
    "growth_cells",
    "stretched_axis",
]

# Two lengths closer than this many cell sizes are the same length.
_TOLERANCE_CELLS = 1e-9

# Up to this many graded cells on one side, sums are taken cell by cell (the
# arithmetic blockMesh's sections are derived from, bit for bit as before);
# beyond, the same quantities come from the geometric series in closed form.
_EXACT_CELLS = 4096

# Steps that settle the round-off of a closed-form count (one or two are
# used; the bound only keeps a pathological ratio like 1 + 1e-16 finite).
_SETTLE_STEPS = 64

# How many box sizes place_refined_box tries against a wall before the one
# that reaches the far wall. Once a gap beside the box cannot be graded, no
# gap one cell shorter can (see _placements), so a handful covers round-off.
_PLACEMENT_TRIES = 8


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
    _sizes: Callable[[], np.ndarray] = field(repr=False)

    @property
    def cells(self) -> int:
        return sum(section.cells for section in self.sections)

    @property
    def uniform(self) -> Section:
        return self.sections[self.uniform_index]

    @cached_property
    def cell_sizes(self) -> np.ndarray:
        """Every cell, in the +axis direction (computed on first use: ``cells`` floats)."""
        return self._sizes()

    def blockmesh_sections(self) -> list[tuple[float, float, float]]:
        """``(length_fraction, cell_fraction, expansion)`` per section."""
        length = self.hi - self.lo
        return [
            (s.length / length, s.cells / self.cells, s.expansion) for s in self.sections
        ]

    def nodes(self) -> np.ndarray:
        """Node coordinates, ``cells + 1`` of them, from ``lo`` to ``hi``."""
        return self.lo + np.concatenate(([0.0], np.cumsum(self.cell_sizes)))


# --------------------------------------------------------------------------- growth


def _count_below(n: int, q: float, h: float, limit: float) -> int:
    """How many of k = 1..n have ``h q**k < limit`` (a prefix: q >= 1)."""
    if h >= limit:
        return 0
    if q <= 1.0:
        return n
    m = min(n, max(0, math.ceil(math.log(limit / h) / math.log(q)) - 1))
    for _ in range(_SETTLE_STEPS):  # round-off of the guess: a step or two
        if m < n and h * q ** (m + 1) < limit:
            m += 1
        elif m > 0 and h * q**m >= limit:
            m -= 1
        else:
            break
    return m


def _geometric_length(m: int, q: float, h: float) -> float:
    """``sum(h q**k for k = 1..m)`` in closed form (accurate for q near 1)."""
    if m == 0:
        return 0.0
    if q <= 1.0:
        return m * h
    return h * q * math.expm1(m * math.log(q)) / (q - 1.0)


def _total(n: int, q: float, h: float, max_cell: float) -> float:
    """Length of the ``n`` cells ``min(h q**k, max_cell)``, k = 1..n."""
    if n <= _EXACT_CELLS:
        sizes = h * q ** np.arange(1, n + 1)
        return float(np.minimum(sizes, max_cell).sum())
    m = _count_below(n, q, h, max_cell)
    return _geometric_length(m, q, h) + (n - m) * max_cell


def _fewest_cells(target: float, h: float, q: float, max_cell: float) -> int:
    """The fewest cells ``n >= 1`` with ``_total(n, q) >= target``.

    A first guess inverts the geometric series (then the capped cells), and a
    step or two of the exact total settles round-off.
    """
    free = _count_below(2**62, q, h, max_cell)  # cells below the cap, however many
    grown = _geometric_length(free, q, h)
    if target <= grown and q > 1.0:
        guess = math.ceil(math.log1p(target * (q - 1.0) / (h * q)) / math.log(q))
    elif target <= grown:  # q == 1: every cell is h
        guess = math.ceil(target / h)
    else:
        guess = free + math.ceil((target - grown) / max_cell)
    n = max(1, guess)
    for _ in range(_SETTLE_STEPS):  # round-off of the guess: a step or two
        if n > 1 and _total(n - 1, q, h, max_cell) >= target:
            n -= 1
        elif _total(n, q, h, max_cell) < target:
            n += 1
        else:
            break
    return n


@dataclass(frozen=True)
class _Growth:
    """``n`` cells outward from a uniform region of size ``h``: ``min(h q**k, max_cell)``."""

    n: int
    q: float
    h: float
    max_cell: float

    @cached_property
    def _exact(self) -> list[float] | None:
        """The sizes one by one when there are few of them, else None."""
        if self.n > _EXACT_CELLS:
            return None
        return [min(self.h * self.q**k, self.max_cell) for k in range(1, self.n + 1)]

    def sizes(self) -> np.ndarray:
        if self._exact is not None:
            return np.array(self._exact, dtype=float)
        m = _count_below(self.n, self.q, self.h, self.max_cell)
        growing = self.h * self.q ** np.arange(1, m + 1)
        return np.concatenate((growing, np.full(self.n - m, self.max_cell)))

    def length(self) -> float:
        if self._exact is not None:
            return float(sum(self._exact))
        return _total(self.n, self.q, self.h, self.max_cell)

    def growing(self) -> tuple[int, float, float]:
        """Cells below the cap (within 1e-12): their count, length and last / first size."""
        limit = self.max_cell * (1 - 1e-12)
        if self._exact is not None:
            growing = [c for c in self._exact if c < limit]
            if not growing:
                return 0, 0.0, 1.0
            return len(growing), float(sum(growing)), growing[-1] / growing[0]
        m = _count_below(self.n, self.q, self.h, limit)
        if m == 0:
            return 0, 0.0, 1.0
        return m, _geometric_length(m, self.q, self.h), self.q ** (m - 1)


def _gradable(gap: float, h: float, max_expansion: float, max_cell: float) -> bool:
    """Whether :func:`growth_cells` can fill ``gap`` (the zero gap included)."""
    if gap <= _TOLERANCE_CELLS * h:
        return True
    n = _fewest_cells(gap * (1 - 1e-12), h, max_expansion, max_cell)
    return n * h <= gap * (1 + 1e-12)


def _growth(gap: float, h: float, max_expansion: float, max_cell: float) -> _Growth | None:
    """The cells of :func:`growth_cells`, described by their count and ratio."""
    if gap <= _TOLERANCE_CELLS * h:
        return _Growth(0, 1.0, h, max_cell)
    n = _fewest_cells(gap * (1 - 1e-12), h, max_expansion, max_cell)
    if n * h > gap * (1 + 1e-12):
        return None
    low, high = 1.0, max_expansion
    for _ in range(200):
        mid = 0.5 * (low + high)
        if _total(n, mid, h, max_cell) < gap:
            low = mid
        else:
            high = mid
    return _Growth(n, 0.5 * (low + high), h, max_cell)


def growth_cells(gap: float, h: float, max_expansion: float, max_cell: float) -> list[float] | None:
    """Cells filling ``gap`` outward from a uniform region of cell size ``h``.

    The k-th cell (k = 1 next to the uniform region) is ``min(h q**k, max_cell)``
    with one ratio ``1 <= q <= max_expansion``, so sizes never shrink, no two
    neighbours (the uniform cell included) differ by more than
    ``max_expansion`` and none exceeds ``max_cell``. The fewest cells that
    fit are used. Returns ``None`` when no such sequence fills ``gap`` exactly
    (a gap shorter than a few cells that is not a whole number of them), and
    ``[]`` for a zero gap. (The list has one float per cell; the mesh itself
    is graded without it.)
    """
    growth = _growth(gap, h, max_expansion, max_cell)
    return None if growth is None else growth.sizes().tolist()


# --------------------------------------------------------------------------- the box


def _placements(first: int, room: float, h: float, tol: float) -> list[int]:
    """Box sizes (cells) to try against one wall, fewest first, within ``room``.

    The gap left beyond the box shrinks by h per extra cell. A gap g is
    gradable when it lies in [m h, T_m] for some m (T_m: m cells at the
    largest ratio), and T_m - T_(m-1) >= h; so if g fails, g - h fails too,
    all the way down to the gap below one cell, which is gradable only when
    it is zero: the box that reaches the far wall. Hence a few sizes (for
    round-off) and that last one are all there is to try.
    """
    last = math.floor((room + tol) / h)
    while last > 0 and last * h > room + tol:
        last -= 1
    sizes = list(range(first, min(first + _PLACEMENT_TRIES, last + 1)))
    if last >= first + _PLACEMENT_TRIES:
        sizes.append(last)
    return sizes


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
        return _gradable(box_lo - lo, h, max_expansion, max_cell) and _gradable(
            hi - box_hi, h, max_expansion, max_cell
        )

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
    for n_low in _placements(cells_for(need_hi - lo), hi - lo, h, tol):
        if acceptable(lo, n_low):
            options.append((n_low, lo))
            break
    for n_high in _placements(cells_for(hi - need_lo), hi - lo, h, tol):
        if acceptable(hi - n_high * h, n_high):
            options.append((n_high, hi - n_high * h))
            break
    if options:
        n, first = min(options)
        return snapped(first, n)

    raise ValueError(
        f"no uniform box of cells {h:.6g} m covering [{need_lo:.6g}, {need_hi:.6g}] "
        f"leaves gradable gaps in [{lo:.6g}, {hi:.6g}]; lengthen the domain or make "
        f"its length a whole number of cells"
    )


# --------------------------------------------------------------------------- one axis


def _uniform_cells(lo: float, hi: float, h: float) -> int:
    n = round((hi - lo) / h)
    if n < 1 or abs(n * h - (hi - lo)) > 1e-6 * h:
        raise ValueError(
            f"the length {hi - lo:.6g} m holds {(hi - lo) / h:.6g} cells of {h:.6g} m, "
            f"not a whole number"
        )
    return n


def _graded_sections(growth: _Growth, gap: float) -> list[Section]:
    """Sections for ``growth`` (outward order) filling ``gap``: growth, then cap."""
    if growth.n == 0:
        return []
    count, length, expansion = growth.growing()
    capped = growth.n - count
    sections = []
    if count:
        sections.append(Section(gap if not capped else length, count, expansion))
    if capped:
        sections.append(Section(gap - length, capped, 1.0))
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
        n = _uniform_cells(lo, hi, h)
        return AxisGrading(lo, hi, (Section(hi - lo, n, 1.0),), 0, lambda: np.full(n, (hi - lo) / n))
    n = _uniform_cells(box_lo, box_hi, h)
    gap_lo, gap_hi = box_lo - lo, hi - box_hi
    below = _growth(gap_lo, h, max_expansion, max_cell)
    above = _growth(gap_hi, h, max_expansion, max_cell)
    if below is None or above is None:
        raise ValueError(
            f"a gap of {gap_lo if below is None else gap_hi:.6g} m beside the uniform box "
            f"cannot be graded from {h:.6g} m cells"
        )
    lower = [_reversed(s) for s in reversed(_graded_sections(below, gap_lo))]
    upper = _graded_sections(above, gap_hi)
    sections = (*lower, Section(box_hi - box_lo, n, 1.0), *upper)

    def sizes() -> np.ndarray:
        # Each graded side scaled so that its sizes sum to its gap exactly.
        low = below.sizes()[::-1] * (gap_lo / below.length()) if below.n else np.empty(0)
        high = above.sizes() * (gap_hi / above.length()) if above.n else np.empty(0)
        return np.concatenate((low, np.full(n, (box_hi - box_lo) / n), high))

    return AxisGrading(lo, hi, sections, len(lower), sizes)


# --------------------------------------------------------------------------- stretched axes


def _geometric_sizes(length: float, cells: int, expansion: float) -> np.ndarray:
    """``cells`` sizes growing geometrically by ``expansion`` (last over first) over ``length``."""
    if cells == 1 or expansion == 1.0:
        return np.full(cells, length / cells)
    q = expansion ** (1.0 / (cells - 1))
    sizes = q ** np.arange(cells)
    return sizes * (length / sizes.sum())


def stretched_axis(lo: float, hi: float, cells: int, ratio: float, wall_lo: bool, wall_hi: bool) -> AxisGrading:
    """``cells`` cells from ``lo`` to ``hi``, the smallest at the walls: largest over smallest is
    ``ratio`` (1: uniform). Two walls: two halves of ``cells / 2`` (``cells`` even), mirrored;
    one wall: one section growing away from it; none: uniform. blockMesh's sections."""
    length = hi - lo
    if ratio == 1.0 or not (wall_lo or wall_hi) or cells == 1:
        return AxisGrading(lo, hi, (Section(length, cells, 1.0),), 0, lambda: np.full(cells, length / cells))
    if wall_lo and wall_hi:
        half = cells // 2
        lower, upper = Section(length / 2, half, ratio), Section(length / 2, cells - half, 1.0 / ratio)
        sections: tuple[Section, ...] = (lower, upper)
    else:
        sections = (Section(length, cells, ratio if wall_lo else 1.0 / ratio),)

    def sizes() -> np.ndarray:
        return np.concatenate([_geometric_sizes(s.length, s.cells, s.expansion) for s in sections])

    return AxisGrading(lo, hi, sections, 0, sizes)
