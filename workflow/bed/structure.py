"""The structure of a bed: solid fraction against height, its surface, the protrusion of its grains.

All in numpy, O(spheres + surface columns), on the bed's own frame: ``axis``
the wall-normal axis (heights measured from the wall at ``low[axis]``), the two
others periodic over ``low``..``high``.

- :func:`solid_fraction_profile`: the solid volume in slices (default 0.25 D)
  over the slice's volume, each sphere cut exactly (spherical caps);
- :func:`surface_heights`: the bed's surface on a grid of columns D/4 apart,
  each column's height the highest point of any sphere above it;
- :func:`protrusion`: each sphere's top above the local mean crest around it
  (the surface spheres' tops within ``window`` D, weighted by their exposed
  area, the sphere left out), in D;
- :func:`water_work`: the documented water-working rule (the study's own is not
  published: REFERENCE.md section 1): the spheres protruding more than
  ``threshold`` D above the local mean crest are removed, all of them at
  once, and the surface is made again, until none protrudes so far. Below a
  threshold of about 0.55 D the rule erodes a random bed layer by layer (each
  removal exposes neighbours that then protrude): measured on a 6355-sphere
  bed, 0.6 D removes 3 % of it and 0.5 D more than ``MAX_REMOVED_FRACTION``
  within 14 rounds, which is refused (benchmarks/beds.py --choices).
"""

from __future__ import annotations

import math
import numpy as np

from ..scene.bed_file import BedFrame

__all__ = [
    "BedFrame", "MAX_REMOVED_FRACTION", "solid_fraction_profile", "surface_heights", "protrusion",
    "surface_spheres", "water_work", "bulk_fraction", "COLUMNS_PER_DIAMETER", "BULK_MARGIN_D",
]

COLUMNS_PER_DIAMETER = 4
"""Surface columns per diameter along each periodic axis."""
EXPOSED_FRACTION = 0.25
"""A surface sphere is highest above at least this fraction of its cross-section."""
MAX_REMOVED_FRACTION = 0.25
"""Water-working that removes more than this share of the spheres is refused: it erodes, not works."""
BULK_MARGIN_D = 1.5
"""The bulk fraction leaves out this many diameters above the wall and below the crest."""


def _cap_volume(radius: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Volume of a sphere below a plane cutting it ``depth`` above its lowest point (clamped to 0..2R)."""
    h = np.clip(depth, 0.0, 2.0 * radius)
    return math.pi * h * h * (3.0 * radius - h) / 3.0


def solid_fraction_profile(frame: BedFrame, position: np.ndarray, diameter: np.ndarray,
                           slice_d: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """``(edges, fraction)``: slice edges (m above the wall, from 0 to past the crest) and each
    slice's solid fraction."""
    radius = 0.5 * np.asarray(diameter, dtype=float)
    height = frame.heights(position)
    top = float((height + radius).max()) if len(radius) else 0.0
    step = slice_d * frame.diameter
    edges = np.arange(0.0, top + step, step)
    volume_below = _cap_volume(radius[:, None], edges[None, :] - (height - radius)[:, None]).sum(axis=0)
    return edges, np.diff(volume_below) / (frame.area * step)


def bulk_fraction(edges: np.ndarray, fraction: np.ndarray, crest: float, diameter: float) -> float:
    """The mean fraction of the slices from ``BULK_MARGIN_D`` D above the wall to as far below the
    crest (m above the wall); NaN when the bed is too thin to have a bulk."""
    low, high = BULK_MARGIN_D * diameter, crest - BULK_MARGIN_D * diameter
    inside = (edges[:-1] >= low - 1e-12 * diameter) & (edges[1:] <= high + 1e-12 * diameter)
    return float(fraction[inside].mean()) if inside.any() else math.nan


def _columns(frame: BedFrame) -> tuple[np.ndarray, np.ndarray]:
    """The counts of columns along the two periodic axes and their spacings (m)."""
    a, b = frame.plane_axes
    length = np.array([frame.high[a] - frame.low[a], frame.high[b] - frame.low[b]])
    counts = np.maximum(1, np.round(length / frame.diameter * COLUMNS_PER_DIAMETER)).astype(int)
    return counts, length / counts


def surface_heights(frame: BedFrame, position: np.ndarray, diameter: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(heights, owner)``: on the columns (na x nb), the highest sphere point above each column
    (m above the wall; 0, the wall, where no sphere covers it) and the sphere giving it (-1 where none)."""
    counts, spacing = _columns(frame)
    a, b = frame.plane_axes
    position = np.asarray(position, dtype=float)
    radius = 0.5 * np.asarray(diameter, dtype=float)
    heights = np.zeros(counts.prod())  # a column no sphere covers sees the wall
    owner = np.full(counts.prod(), -1, dtype=np.int64)
    if not len(radius):
        return heights.reshape(counts), owner.reshape(counts)
    reach = int(math.ceil(radius.max() / spacing.min())) + 1
    offsets = np.arange(-reach, reach + 1)
    plane = (position[:, [a, b]] - np.array([frame.low[a], frame.low[b]])) / spacing  # in columns
    base = np.floor(plane).astype(np.int64)
    centre_height = frame.heights(position)
    for da in offsets:  # (2 reach + 1)^2 vectorised passes over the spheres: no loop over them
        for db in offsets:
            col = base + np.array([da, db])
            gap = (col + 0.5 - plane) * spacing  # column centre minus sphere centre, m
            r2 = (gap**2).sum(axis=1)
            cover = r2 < radius**2
            if not cover.any():
                continue
            top = centre_height[cover] + np.sqrt(radius[cover] ** 2 - r2[cover])
            index = (np.mod(col[cover, 0], counts[0]) * counts[1] + np.mod(col[cover, 1], counts[1]))
            # highest first, so that the first write per column wins below
            order = np.lexsort((-top, index))
            index, top, who = index[order], top[order], np.flatnonzero(cover)[order]
            first = np.r_[True, index[1:] != index[:-1]]
            index, top, who = index[first], top[first], who[first]
            higher = top > heights[index]
            heights[index[higher]] = top[higher]
            owner[index[higher]] = who[higher]
    return heights.reshape(counts), owner.reshape(counts)


def _disc_sum(frame: BedFrame, field: np.ndarray, window_d: float) -> np.ndarray:
    """The sum of ``field`` over a disc of radius ``window_d`` D around each column (periodic, by FFT)."""
    counts, spacing = _columns(frame)
    ia = np.fft.fftfreq(counts[0], 1.0 / counts[0]) * spacing[0]
    ib = np.fft.fftfreq(counts[1], 1.0 / counts[1]) * spacing[1]
    disc = ((ia[:, None] ** 2 + ib[None, :] ** 2) <= (window_d * frame.diameter) ** 2).astype(float)
    return np.fft.irfft2(np.fft.rfft2(field) * np.fft.rfft2(disc), s=tuple(counts))


def protrusion(frame: BedFrame, position: np.ndarray, diameter: np.ndarray, window_d: float) -> np.ndarray:
    """Each sphere's top above the local mean crest around it, in D.

    The local mean crest at a sphere is the mean top of the surface spheres (those highest above
    some column) within ``window_d`` D of its centre's column, each weighted by the columns it is
    highest above (its exposed area), the sphere itself left out: a grain perched on the layer
    protrudes by about half a diameter or more, one of a flat layer by about nothing.
    """
    counts, spacing = _columns(frame)
    a, b = frame.plane_axes
    position = np.asarray(position, dtype=float)
    top = frame.heights(position) + 0.5 * np.asarray(diameter, dtype=float)
    exposed, owner = _exposure(frame, position, diameter)
    surface = exposed >= EXPOSED_FRACTION
    owned = (owner >= 0) & surface[np.maximum(owner, 0)]
    crest = np.where(owned, top[np.maximum(owner, 0)], 0.0)
    total = _disc_sum(frame, crest, window_d)
    weight = _disc_sum(frame, owned.astype(float), window_d)
    area = np.where(surface, np.bincount(owner[owner >= 0], minlength=len(top)), 0).astype(float)
    ja = np.mod(np.floor((position[:, a] - frame.low[a]) / spacing[0]).astype(np.int64), counts[0])
    jb = np.mod(np.floor((position[:, b] - frame.low[b]) / spacing[1]).astype(np.int64), counts[1])
    others = np.maximum(weight[ja, jb] - area, 1e-9)
    mean = (total[ja, jb] - area * top) / others
    return (top - mean) / frame.diameter


def _exposure(frame: BedFrame, position: np.ndarray, diameter: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sphere's exposed fraction (the columns it is highest above over its own cross-section, in
    columns) and the columns' owners."""
    counts, spacing = _columns(frame)
    _, owner = surface_heights(frame, position, diameter)
    columns = np.bincount(owner[owner >= 0], minlength=len(diameter)).astype(float)
    section = math.pi * (0.5 * np.asarray(diameter, dtype=float)) ** 2 / float(spacing.prod())
    return columns / section, owner


def surface_spheres(frame: BedFrame, position: np.ndarray, diameter: np.ndarray) -> np.ndarray:
    """The indices of the surface spheres: those highest above at least ``EXPOSED_FRACTION`` of their own
    cross-section (a sphere seen only through a gap between its neighbours is not one)."""
    exposed, _ = _exposure(frame, position, diameter)
    return np.flatnonzero(exposed >= EXPOSED_FRACTION)


def water_work(frame: BedFrame, position: np.ndarray, diameter: np.ndarray, threshold_d: float,
               window_d: float, max_rounds: int = 100) -> tuple[np.ndarray, int]:
    """``(kept, rounds)``: a boolean mask of the spheres left once none protrudes more than
    ``threshold_d`` D above the local mean crest, and the rounds it took."""
    kept = np.ones(len(diameter), dtype=bool)
    for rounds in range(1, max_rounds + 1):
        index = np.flatnonzero(kept)
        over = protrusion(frame, position[index], diameter[index], window_d) > threshold_d
        if not over.any():
            return kept, rounds - 1
        kept[index[over]] = False
        if (~kept).mean() > MAX_REMOVED_FRACTION:
            raise ValueError(
                f"a threshold of {threshold_d:g} D erodes the bed layer by layer (more than "
                f"{MAX_REMOVED_FRACTION:.0%} of the spheres removed after {rounds} rounds): a threshold "
                f"of 0.6 D or more (a grain perched on its neighbours stands about 0.8 D above them)"
            )
    raise ValueError(f"a threshold whose water-working ends within {max_rounds} rounds")
