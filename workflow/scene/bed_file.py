"""The bed file: the spheres of a bed and how they were made, in HDF5 (``docs/beds.md``).

Layout (format ``entrain-bed``, version 1; SI units)::

    /                 attrs: format, version, units, recipe (JSON: the bed's parameters as the
                      scene gave them, and the cell, diameter, density, gravity they were made
                      for), made_by (entrain and YADE versions), settle (JSON: DEM steps, time,
                      unbalanced force, largest speed, settled, quenches), report (JSON: the
                      numbers of workflow/bed/report.py)
    /spheres/position (N, 3) float64, m, the centres in scene coordinates
    /spheres/diameter (N,)   float64, m
    /spheres/fixed    (N,)   bool, centre below the bed's fixed_below height
    /report/slice_edges (S + 1,), m above the wall; /report/solid_fraction (S,)
    /report/protrusion_before, /report/protrusion_after: the surface spheres' protrusions, D

:func:`write_bed` writes it beside its final name and renames it (never a half
file); :func:`read_bed` reads it through ``workflow/safe_read.py``: every dataset's
kind, shape and size judged before it is read, a file not in this layout refused
in one line naming the key. :func:`bed_spheres` is the ``bed:`` source's reader: the
file's spheres once its recipe is the one the scene's source and cell ask for.

How many spheres: ``count``, or from ``height`` h (in D) the spheres whose
volume fills the cell to h at the random dense packing fraction expected at
the deposition friction, :func:`expected_packing` (0.64 frictionless, 0.60
at 0.45, 0.55 at 1 and above, linear between: the values the issue names
for random dense packings of frictional spheres, in line with Silbert 2010,
Soft Matter 6, 2918; measured for our beds in docs/beds.md).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import SceneError
from ..safe_read import h5_dataset, h5_read, open_hdf5, shown
from .dem_step import shortest_yade_period
from .flow import boundary_kinds
from .messages import _fmt
from .particles import BedRecipe, BedSpheres

if TYPE_CHECKING:
    from .models import Scene

__all__ = [
    "BedContents", "BedFrame", "write_bed", "read_bed", "bed_frame", "bed_sources", "expected_recipe",
    "expected_packing", "sphere_count", "bed_spheres", "BED_FORMAT", "MAX_BED_BYTES",
]

BED_FORMAT = ("entrain-bed", 1)
MAX_BED_SPHERES = 200_000
MAX_BED_BYTES = 1 << 30
_WHAT = "a bed file written by `entrain bed` (docs/beds.md)"
_ATTR_BYTES = 1 << 20


@dataclass(frozen=True)
class BedFrame:
    """The cell of a bed: ``low``, ``high`` (m), the wall-normal ``axis``; ``diameter`` D, the mean (m)."""

    low: np.ndarray
    high: np.ndarray
    axis: int
    diameter: float

    @property
    def plane_axes(self) -> tuple[int, int]:
        a, b = (k for k in range(3) if k != self.axis)
        return a, b

    @property
    def area(self) -> float:
        a, b = self.plane_axes
        return float((self.high[a] - self.low[a]) * (self.high[b] - self.low[b]))

    def heights(self, position: np.ndarray) -> np.ndarray:
        return np.asarray(position, dtype=float)[:, self.axis] - float(self.low[self.axis])


_PACKING = ((0.0, 0.64), (0.45, 0.60), (1.0, 0.55))


def expected_packing(friction: float) -> float:
    """The random dense packing fraction expected at a deposition friction (see the module's text)."""
    mu, phi = zip(*_PACKING)
    return float(np.interp(friction, mu, phi))


def bed_sources(scene: Scene) -> list[int]:
    """The indices of the scene's ``bed:`` sources."""
    return [i for i, source in enumerate(scene.particles.spheres) if isinstance(source, BedSpheres)]


def _key(index: int) -> str:
    return f"particles.spheres[{index}].bed"


def bed_frame(scene: Scene, index: int, diameter: float) -> BedFrame:
    """The cell the bed of source ``index`` lies in; SceneError (one line) where the scene has none."""
    gravity = np.asarray(scene.gravity, dtype=float)
    axis = int(np.argmax(np.abs(gravity)))
    others = [a for a in range(3) if a != axis]
    kinds = boundary_kinds(scene)
    face = f"{'xyz'[axis]}min"
    if not gravity[axis] < 0 or np.any(gravity[others] != 0):
        raise SceneError(f"{_key(index)}: got gravity {_fmt(list(scene.gravity))}; accepted: gravity along one "
                         f"axis, toward the domain's minimum there (the bed settles on that wall)")
    if kinds[face] != "wall" or not all(scene.domain.periodic[a] for a in others):
        raise SceneError(f"{_key(index)}: got the {face} face {kinds[face]} and periodic {list(scene.domain.periodic)}; "
                         f"accepted: a wall at {face} and the two other axes periodic (the bed's cell)")
    low, high = np.array(scene.domain.min, dtype=float), np.array(scene.domain.max, dtype=float)
    spread = scene.particles.spheres[index].bed.polydispersity
    shortest = shortest_yade_period(diameter * (1.0 + spread), diameter * (1.0 - spread))
    if np.any(np.delete(high - low, axis) <= shortest):
        raise SceneError(f"{_key(index)}: got a cell {_fmt(np.delete(high - low, axis).tolist())} m across for "
                         f"spheres of {diameter:.6g} m; accepted: more than {shortest:.6g} m, 2 (D_max + 0.5 D_min), "
                         f"along each periodic axis (YADE's periodic collider misses pairs whose boxes pass half "
                         f"the cell)")
    return BedFrame(low=low, high=high, axis=axis, diameter=float(diameter))


def _diameter_density(scene: Scene, index: int) -> tuple[float, float]:
    source, defaults = scene.particles.spheres[index], scene.particles.defaults
    diameter = source.diameter if source.diameter is not None else defaults.diameter
    density = source.density if source.density is not None else defaults.density
    for name, value, what in (("diameter", diameter, "a diameter, m"), ("density", density, "a density, kg/m3")):
        if value is None:
            raise SceneError(f"particles.spheres[{index}].{name}: got nothing; accepted: {what}, in the source or "
                             f"particles.defaults (the bed needs one)")
    return float(diameter), float(density)


def sphere_count(recipe: BedRecipe, frame: BedFrame) -> int:
    """The spheres rained: ``count``, or those filling the cell to ``height`` at the expected packing."""
    if recipe.count is not None:
        return int(recipe.count)
    mean_volume = math.pi / 6.0 * frame.diameter**3 * (1.0 + recipe.polydispersity**2)
    return max(1, round(expected_packing(recipe.friction) * frame.area * recipe.thickness * frame.diameter
                        / mean_volume))


def expected_recipe(scene: Scene, index: int) -> dict[str, Any]:
    """What the bed file of source ``index`` must record (JSON-plain)."""
    recipe: BedRecipe = scene.particles.spheres[index].bed
    diameter, density = _diameter_density(scene, index)
    frame = bed_frame(scene, index, diameter)
    made = recipe.model_dump(mode="json", exclude={"file"})
    made["height"] = recipe.thickness
    made.update({
        "diameter": diameter, "density": density, "gravity": [float(g) for g in scene.gravity],
        "cell_min": frame.low.tolist(), "cell_max": np.where(np.arange(3) == frame.axis, frame.low, frame.high).tolist(),
        "axis": frame.axis,
    })
    return made


@dataclass
class BedContents:
    position: np.ndarray
    diameter: np.ndarray
    fixed: np.ndarray
    recipe: dict[str, Any]
    settle: dict[str, Any]
    report: dict[str, Any]
    made_by: str


def write_bed(path: Path, bed: BedContents, profile: tuple[np.ndarray, np.ndarray],
              protrusion: tuple[np.ndarray, np.ndarray]) -> None:
    import h5py  # deferred: h5py

    path = Path(path)
    partial = path.with_name(path.name + ".partial")
    with h5py.File(partial, "w") as out:
        out.attrs["format"], out.attrs["version"] = BED_FORMAT
        out.attrs["units"] = "SI"
        out.attrs["recipe"] = json.dumps(bed.recipe, sort_keys=True)
        out.attrs["settle"] = json.dumps(bed.settle, sort_keys=True)
        out.attrs["report"] = json.dumps(bed.report, sort_keys=True)
        out.attrs["made_by"] = bed.made_by
        spheres = out.create_group("spheres")
        spheres.create_dataset("position", data=np.asarray(bed.position, dtype=np.float64))
        spheres.create_dataset("diameter", data=np.asarray(bed.diameter, dtype=np.float64))
        spheres.create_dataset("fixed", data=np.asarray(bed.fixed, dtype=bool))
        report = out.create_group("report")
        report.create_dataset("slice_edges", data=np.asarray(profile[0], dtype=np.float64))
        report.create_dataset("solid_fraction", data=np.asarray(profile[1], dtype=np.float64))
        report.create_dataset("protrusion_before", data=np.asarray(protrusion[0], dtype=np.float64))
        report.create_dataset("protrusion_after", data=np.asarray(protrusion[1], dtype=np.float64))
    os.replace(partial, path)


def _refuse(key: str, path: Path, problem: str) -> SceneError:
    return SceneError(f"{key}: got {shown(path)}, {problem}; accepted: {_WHAT}")


def _json_attr(history: Any, name: str, key: str, path: Path) -> dict[str, Any]:
    value = history.attrs.get(name)
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if not isinstance(value, str) or len(value) > _ATTR_BYTES:
        raise _refuse(key, path, f"whose {name} attribute is missing or not text")
    try:
        parsed = json.loads(value)
    except (ValueError, RecursionError):
        parsed = None
    if not isinstance(parsed, dict):
        raise _refuse(key, path, f"whose {name} attribute is not a JSON object")
    return parsed


def read_bed(key: str, path: Path) -> BedContents:
    """The spheres and the recipe of the bed file ``path``; SceneError (one line) naming ``key``."""
    path = Path(path)
    with open_hdf5(path, key, MAX_BED_BYTES, _WHAT) as history:
        fmt, version = history.attrs.get("format"), history.attrs.get("version")
        if isinstance(fmt, bytes):
            fmt = fmt.decode("ascii", "replace")
        if fmt != BED_FORMAT[0] or not isinstance(version, (int, np.integer)) or int(version) != BED_FORMAT[1]:
            raise _refuse(key, path, f"of format {str(fmt)[:40]!r} version {str(version)[:20]}")
        recipe = _json_attr(history, "recipe", key, path)
        settle = _json_attr(history, "settle", key, path)
        report = _json_attr(history, "report", key, path)
        made_by = history.attrs.get("made_by", "")
        made_by = made_by.decode("utf-8", "replace") if isinstance(made_by, bytes) else str(made_by)[:200]
        limit = MAX_BED_SPHERES * 3 * 8

        def read(name: str, ndim: int, dtype: str, trailing: tuple[int, ...] = ()) -> np.ndarray:
            found = h5_dataset(history, name, key, path, _WHAT, ndim=ndim, dtype=dtype, max_bytes=limit,
                               trailing=trailing)
            return h5_read(found, key, path, _WHAT, max_bytes=limit)

        position = np.asarray(read("spheres/position", 2, "f", (3,)), dtype=float)
        diameter = np.asarray(read("spheres/diameter", 1, "f"), dtype=float)
        fixed = read("spheres/fixed", 1, "b")
    count = len(position)
    if not 1 <= count <= MAX_BED_SPHERES or diameter.shape != (count,) or fixed.shape != (count,):
        raise _refuse(key, path, f"whose spheres/position, diameter and fixed hold {count}, {len(diameter)} and "
                                 f"{len(fixed)} spheres")
    if not (np.isfinite(position).all() and np.isfinite(diameter).all() and (diameter > 0).all()):
        raise _refuse(key, path, "whose positions or diameters are not finite (diameters > 0)")
    return BedContents(position=position, diameter=diameter, fixed=fixed.astype(bool), recipe=recipe,
                       settle=settle, report=report, made_by=made_by)


def _same(recorded: Any, expected: Any) -> bool:
    if isinstance(expected, (list, tuple)):
        return isinstance(recorded, (list, tuple)) and len(recorded) == len(expected) and all(
            _same(r, e) for r, e in zip(recorded, expected))
    if isinstance(expected, float) and isinstance(recorded, (int, float)) and not isinstance(recorded, bool):
        return math.isclose(float(recorded), expected, rel_tol=1e-12, abs_tol=1e-300)
    return type(recorded) is type(expected) and recorded == expected


def bed_spheres(scene: Scene, index: int) -> BedContents:
    """The spheres of the scene's ``bed:`` source ``index``, read from its file once the file's recipe
    is the one the source and the scene's cell ask for (SceneError, one line, otherwise)."""
    key = f"{_key(index)}.file"
    path = Path(scene.particles.spheres[index].bed.file)
    if not os.path.lexists(path):
        raise SceneError(f"{key}: got {shown(path)}, which does not exist; accepted: a bed file made by "
                         f"`entrain bed SCENE` (it writes the file the source names)")
    expected = expected_recipe(scene, index)
    contents = read_bed(key, path)
    for name, value in expected.items():
        if not _same(contents.recipe.get(name), value):
            raise SceneError(
                f"{_key(index)}.{name}: got {_fmt(value)} in the scene, but {shown(path)} was made with "
                f"{_fmt(contents.recipe.get(name))}; accepted: the bed's own recipe, or a new bed made by "
                f"`entrain bed SCENE`"
            )
    return contents
