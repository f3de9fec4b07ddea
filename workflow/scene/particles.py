"""The ``particles:`` block: shared defaults, a table of materials, and sources of spheres.

::

    particles:
      defaults: {diameter, density, material, fixed, motion, initial_velocity}
      materials: {NAME: {model, contact_time, restitution, ...}, ...}
      spheres:                       # a list; each entry is one source
        - position: [x, y, z]        # one sphere, any default overridden
        - file: bed.csv              # CSV (x, y, z, ...) or a particles.h5 at a time
        - lattice: {box, spacing | counts, jitter, seed}
        - random: {box, solid_fraction | count, seed, diameter_range}
        - bed: {file, height | count, friction, polydispersity, seed, fixed_below, water_working, window, base}

A source other than an inline sphere may override the defaults too (for the
spheres whose file has no such column). The spheres themselves are loaded
into arrays by workflow/scene/sources.py; these models only hold the text.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import Discriminator, Field, Tag, ValidationInfo, field_validator, model_validator

from ..errors import SceneError
from .base import (
    Box,
    Count,
    Flag,
    Number,
    Vector,
    Velocity,
    _Model,
    _Refused,
    _check_max_above_min,
    _POSITION,
    _VELOCITY,
)
from .messages import HERE, _fmt
from .motions import MaterialSpec, Motion

__all__ = [
    "ParticlesSpec",
    "SphereDefaults",
    "InlineSphere",
    "FileSpheres",
    "LatticeSpheres",
    "RandomSpheres",
    "BedSpheres",
    "BedRecipe",
    "BedBase",
    "MAX_SPHERES",
    "SOURCE_KINDS",
]

MAX_SPHERES = 200_000
"""Spheres in one scene: 30 times the reference study's bed (6355), far below what
the checks (O(N) memory) or the wire can hold."""

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")

_AxisCount = Annotated[Count, Field(ge=1, le=MAX_SPHERES)]  # within int64 before numpy sees it

_NAME = r"^[A-Za-z][A-Za-z0-9_-]{0,63}$"
_NAME_TEXT = "a name of letters, digits, '_' and '-', starting with a letter, at most 64 characters"
_DIAMETER = "a diameter > 0, m, from 1e-6 to 1000"
_DENSITY = "a density > 0, kg/m3, from 0.001 to 1e5"
_MOTION = "null or {kind: fixed | constant | sine | table, ...} (prescribed motion; dem.backend prescribed only)"
_FIXED = "true (held in place) or false (free: moved by the prescribed motion or the DEM)"
_SEED = "an integer seed from 0 to 2^32 - 1"


def _fixed_by_default(motion: Any) -> Any:
    if isinstance(motion, Mapping) and "kind" not in motion:
        return {"kind": "fixed", **motion}
    return motion


class _Properties(_Model):
    """What a sphere has besides its position; null: taken from further out."""

    diameter: Number | None = Field(None, ge=1e-6, le=1e3, description=f"null or {_DIAMETER}")
    density: Number | None = Field(None, ge=1e-3, le=1e5, description=f"null or {_DENSITY}")
    material: str | None = Field(None, description="null or a name in particles.materials")
    fixed: Flag | None = Field(None, description=f"null or {_FIXED}")
    motion: Motion | None = Field(None, description=_MOTION)
    initial_velocity: tuple[Velocity, Velocity, Velocity] | None = Field(
        None, description=f"null or {_VELOCITY}: the velocity at t = 0 (a DEM backend only)"
    )

    @field_validator("motion", mode="before")
    @classmethod
    def _motion_kind(cls, motion: Any) -> Any:
        return _fixed_by_default(motion)


class SphereDefaults(_Properties):
    """Every sphere's property unless its source or the sphere itself says otherwise.

    diameter and density have no default (each sphere must get one somewhere);
    material defaults to the first entry of ``particles.materials`` (``default``
    when the scene has no table);
    fixed to false; motion to none (fixed, with dem.backend prescribed);
    initial_velocity to [0, 0, 0].
    """


class InlineSphere(_Properties):
    """One sphere written out: its centre, and any property of its own."""

    position: Vector = Field(description=f"{_POSITION}: the centre at t = 0")


def _resolve_file(file: str, info: ValidationInfo, suffixes: tuple[str, ...], what: str) -> str:
    """A source's file path, relative to the scene file's folder; the folder resolved, the name kept."""
    if not file or len(file) > 4096 or _CONTROL.search(file):  # a name is printed in messages
        raise _Refused(f"the path of {what}, at most 4096 characters, no control characters")
    path = Path(file)
    if not path.is_absolute():
        base = (info.context or {}).get("base_dir")
        path = (Path(base) if base is not None else Path.cwd()) / path
    if path.suffix.lower() not in suffixes:
        raise _Refused(f"a file ending in {', '.join(suffixes[:-1])} or {suffixes[-1]}" if len(suffixes) > 1
                       else f"a file ending in {suffixes[0]}")
    # The folder is resolved, the name kept as given: its suffix picks the reader, so a
    # link bed.csv -> data.h5 is read as CSV (workflow/scene/sphere_files.py), not as HDF5.
    try:
        folder = path.parent.resolve()
    except (OSError, RuntimeError):  # a symlink loop in the folder (RuntimeError before 3.13)
        raise _Refused(f"the path of {what} whose folder can be resolved (no symlink loop)") from None
    return str(folder / path.name)


class FileSpheres(_Properties):
    """Spheres read from a CSV file or from a ``particles.h5`` written by entrain."""

    file: str = Field(
        description="the path of a .csv file (header x, y, z[, diameter, density, fixed, material, vx, "
                    "vy, vz]) or of a particles.h5 of an earlier run; relative to the scene file",
    )
    time: Number | None = Field(
        None, ge=0, le=1e6,
        description="null (the last row) or a time >= 0, s: the row of particles.h5 nearest to it "
                    "(.h5 only)",
    )

    @field_validator("file")
    @classmethod
    def _resolved(cls, file: str, info: ValidationInfo) -> str:
        return _resolve_file(file, info, (".csv", ".h5", ".hdf5"), "a .csv or .h5 file")

    @model_validator(mode="after")
    def _time_for_h5(self) -> FileSpheres:
        if self.time is not None and Path(self.file).suffix.lower() == ".csv":
            raise SceneError(
                f"{HERE}.time: got {_fmt(self.time)}; accepted: null for a .csv file "
                f"(a time chooses a row of a particles.h5)"
            )
        return self


class Lattice(_Model):
    """Centres on a rectangular lattice in ``box`` (each sphere wholly inside it)."""

    box: Box = Field(description="{min: [x, y, z], max: [x, y, z]}, m: the spheres lie inside it")
    spacing: Number | tuple[Number, Number, Number] | None = Field(
        None, description="null, or a centre-to-centre spacing > 0 (one number or [sx, sy, sz]), m, "
                          "at least the diameter: as many spheres as fit, centred in the box"
    )
    counts: tuple[_AxisCount, _AxisCount, _AxisCount] | None = Field(
        None, description=f"null, or spheres per axis [nx, ny, nz], each 1 to {MAX_SPHERES}: the box split evenly"
    )
    jitter: Number = Field(
        0.0, ge=0, le=1,
        description="a fraction 0..1 of the free gap (spacing - diameter) / 2 by which each centre "
                    "moves at random along every axis (never into a neighbour or out of the box)",
    )
    seed: Count = Field(0, ge=0, le=2**32 - 1, description=_SEED)

    @model_validator(mode="after")
    def _spacing_or_counts(self) -> Lattice:
        if (self.spacing is None) == (self.counts is None):
            raise SceneError(
                f"{HERE}.spacing: got {_fmt(self.spacing)} with counts {_fmt(self.counts)}; "
                f"accepted: exactly one of spacing and counts"
            )
        spacing = self.spacing if isinstance(self.spacing, tuple) else (self.spacing,) * 3
        if self.spacing is not None and min(spacing) <= 0:
            raise SceneError(f"{HERE}.spacing: got {_fmt(self.spacing)}; accepted: spacings > 0, m")
        if self.counts is not None and (min(self.counts) < 1 or math.prod(self.counts) > MAX_SPHERES):
            # judged as Python integers: a count past int64 never reaches an array
            raise SceneError(
                f"{HERE}.counts: got {_fmt(self.counts)}; accepted: integers >= 1 whose product is at most "
                f"{MAX_SPHERES} (the spheres of a scene)"
            )
        return self


class RandomArrangement(_Model):
    """Non-overlapping spheres at random in ``box`` (random sequential addition, seeded).

    Along an axis where the domain is periodic and the box spans the whole
    domain, spheres may straddle the boundary (distances by minimum image).
    """

    box: Box = Field(description="{min: [x, y, z], max: [x, y, z]}, m: the spheres lie inside it")
    solid_fraction: Number | None = Field(
        None, gt=0, le=0.38,
        description="null, or a target solid fraction 0 < phi <= 0.38 of the box (random sequential "
                    "addition jams at 0.383 in bulk; in practice it reaches 0.32 in a closed box 15 diameters "
                    "wide, 0.34 in a periodic one, less with a wide spread of diameters or in a smaller box: "
                    "denser beds want a lattice or a file)",
    )
    count: Count | None = Field(None, ge=1, le=MAX_SPHERES, description=f"null or a count 1..{MAX_SPHERES}")
    seed: Count = Field(0, ge=0, le=2**32 - 1, description=_SEED)
    diameter_range: tuple[Number, Number] | None = Field(
        None, description=f"null (every sphere the source's diameter) or [d_min, d_max], m, each {_DIAMETER}: "
                          "diameters uniform in the range (polydisperse)"
    )

    @model_validator(mode="after")
    def _fraction_or_count(self) -> RandomArrangement:
        if (self.solid_fraction is None) == (self.count is None):
            raise SceneError(
                f"{HERE}.solid_fraction: got {_fmt(self.solid_fraction)} with count {_fmt(self.count)}; "
                f"accepted: exactly one of solid_fraction and count"
            )
        if self.diameter_range is not None:
            low, high = self.diameter_range
            if not 1e-6 <= low <= high <= 1e3:
                raise SceneError(
                    f"{HERE}.diameter_range: got {_fmt(self.diameter_range)}; accepted: [d_min, d_max] "
                    f"with 1e-6 <= d_min <= d_max <= 1000, m"
                )
        return self


class BedBase(_Model):
    """The fixed base a bed is rained onto: one hexagonal layer of fixed spheres of the bed's diameter
    on the wall, each raised at random (workflow/bed/base.py; Kidanemariam & Uhlmann 2014, Biegert et al.
    2017: "a hexagonal layer of fixed spheres at random heights 0 < y0 < D")."""

    kind: Literal["hexagonal"] = Field(description="hexagonal: close-packed in the plane, stretched to fit the cell")
    height_range: Number = Field(
        1.0, ge=0, le=10,
        description="each base sphere's lowest point at a height uniform in 0 to this many diameters above the "
                    "wall, 0 to 10 (seeded by the bed's seed)",
    )


class BedRecipe(_Model):
    """A bed made by ``entrain bed`` (workflow/bed/): spheres rained into the scene's periodic cell,
    settled by YADE under gravity, water-worked, the lowest fixed. The file holds the spheres; the
    other keys say how it was made, and a file made otherwise is refused (docs/beds.md)."""

    file: str = Field(description="the path of the bed's .h5 file (made by `entrain bed SCENE`), relative to "
                                  "the scene file")
    height: Number | None = Field(
        None, gt=0, le=100,
        description="null (with count) or the bed's thickness h, in diameters, > 0 to 100: round(phi A h / v) "
                    "spheres rained, phi the random dense packing at the deposition friction (default 3)",
    )
    count: Count | None = Field(None, ge=1, le=MAX_SPHERES, description=f"null or the spheres rained, 1..{MAX_SPHERES}")
    friction: Number = Field(0.4, ge=0, le=10, description="the friction coefficient during deposition, 0 to 10 "
                                                          "(it sets the packing: 0.64 at 0, about 0.6 at 0.4, 0.55 at 1)")
    polydispersity: Number = Field(0.0, ge=0, le=0.5, description="x, 0 to 0.5: diameters uniform in D (1 +- x)")
    seed: Count = Field(0, ge=0, le=2**32 - 1, description=_SEED)
    fixed_below: Number = Field(1.0, ge=0, le=100, description="the height above the wall, in diameters, 0 to 100, "
                                                               "below which a sphere's centre makes it fixed")
    water_working: Number | None = Field(
        0.6, ge=0.3, le=10,
        description="null (none) or a protrusion, in diameters, 0.3 to 10: the spheres whose top stands more "
                    "than this above the local mean crest are removed, until none is left (below about 0.55 the "
                    "rule erodes the bed layer by layer, and is refused)",
    )
    window: Number = Field(3.0, ge=0.5, le=20, description="the radius of the local mean crest, in diameters, 0.5 to 20")
    base: BedBase | None = Field(
        None, description="null (the spheres settle on the flat wall) or {kind: hexagonal, height_range}: a layer "
                          "of fixed spheres at random heights on the wall, the rained spheres settled onto it",
    )

    @field_validator("file")
    @classmethod
    def _resolved(cls, file: str, info: ValidationInfo) -> str:
        return _resolve_file(file, info, (".h5", ".hdf5"), "an .h5 bed file")

    @model_validator(mode="after")
    def _height_or_count(self) -> BedRecipe:
        if self.height is not None and self.count is not None:
            raise SceneError(
                f"{HERE}.height: got {_fmt(self.height)} with count {_fmt(self.count)}; accepted: one of height "
                f"and count (neither: height 3)"
            )
        return self

    @property
    def thickness(self) -> float | None:
        """The height in diameters (3 when neither height nor count is given), None with a count."""
        if self.count is not None:
            return None
        return 3.0 if self.height is None else float(self.height)


class LatticeSpheres(_Properties):
    lattice: Lattice = Field(description="{box, spacing or counts, jitter, seed}")


class RandomSpheres(_Properties):
    random: RandomArrangement = Field(description="{box, solid_fraction or count, seed, diameter_range}")


class BedSpheres(_Properties):
    bed: BedRecipe = Field(description="{file, height or count, friction, polydispersity, seed, fixed_below, "
                                       "water_working, window, base}")


SOURCE_KINDS: dict[str, type[_Properties]] = {
    "inline": InlineSphere, "file": FileSpheres, "lattice": LatticeSpheres, "random": RandomSpheres,
    "bed": BedSpheres,
}
_SOURCE_KEYS = {"position": "inline", "file": "file", "lattice": "lattice", "random": "random", "bed": "bed"}
SOURCE_TEXT = (
    "one of {position: [x, y, z], ...} (one sphere), {file: PATH, ...}, {lattice: {...}, ...}, "
    "{random: {...}, ...} or {bed: {file: PATH, ...}, ...}"
)


def _source_kind(entry: Any) -> str | None:
    """The tag of a ``particles.spheres`` entry: the one source key it holds, else None."""
    if isinstance(entry, _Properties):
        return next(tag for tag, model in SOURCE_KINDS.items() if isinstance(entry, model))
    if not isinstance(entry, Mapping):
        return None
    kinds = [kind for key, kind in _SOURCE_KEYS.items() if key in entry]
    return kinds[0] if len(kinds) == 1 else None


SphereSource = Annotated[
    Union[
        Annotated[InlineSphere, Tag("inline")],
        Annotated[FileSpheres, Tag("file")],
        Annotated[LatticeSpheres, Tag("lattice")],
        Annotated[RandomSpheres, Tag("random")],
        Annotated[BedSpheres, Tag("bed")],
    ],
    Discriminator(_source_kind),
]


class ParticlesSpec(_Model):
    defaults: SphereDefaults = Field(
        default_factory=SphereDefaults,
        description="{diameter, density, material, fixed, motion, initial_velocity}",
    )
    materials: dict[Annotated[str, Field(pattern=_NAME)], MaterialSpec] = Field(
        default_factory=lambda: {"default": MaterialSpec()},
        description=f"a table {{NAME: {{model, contact_time, restitution, friction, young_modulus, "
                    f"poisson_ratio}}}}, NAME {_NAME_TEXT}",
    )
    spheres: tuple[SphereSource, ...] = Field(
        (), description=f"a list of sources (none: a flow without particles), each {SOURCE_TEXT}"
    )

    @field_validator("materials", mode="before")
    @classmethod
    def _some_materials(cls, materials: Any) -> Any:
        if isinstance(materials, Mapping) and not 1 <= len(materials) <= 1000:
            raise _Refused(f"a table of 1 to 1000 materials, NAME {_NAME_TEXT}")
        return materials

    @property
    def default_material(self) -> str:
        """``defaults.material``, else the table's first entry (``default`` when no table is given)."""
        if self.defaults.material is not None:
            return self.defaults.material
        return next(iter(self.materials))

    @model_validator(mode="after")
    def _known_materials(self) -> ParticlesSpec:
        names = ", ".join(self.materials)
        for key, given in [("particles.defaults.material", self.default_material)] + [
            (f"particles.spheres[{index}].material", source.material)
            for index, source in enumerate(self.spheres)
        ]:
            if given is not None and given not in self.materials:
                raise SceneError(
                    f"{key}: got {_fmt(given)}; accepted: a name in particles.materials ({_fmt(names)[1:-1]})"
                )
        return self


_ONE_PARTICLE = (
    "particles: {defaults, materials, spheres} (the one form for particles: particle.position "
    "became particles.spheres[i].position, particle.diameter, density, motion and initial_velocity "
    "particles.defaults.*, particle.material an entry of particles.materials; docs/scene-schema.md)"
)


def refuse_one_particle_block(data: Any) -> None:
    """The old ``particle:`` block, refused with the one line that says what replaces it."""
    if isinstance(data, Mapping) and "particle" in data:
        raise SceneError(f"particle: got a one-particle block; accepted: {_ONE_PARTICLE}")


def replacement_key(keys: list[str]) -> str:
    """The ``particles.*`` key that replaces an old ``particle.*`` dotted key."""
    rest = keys[1:]
    if not rest:
        return "particles.defaults / particles.spheres.0"
    if rest[0] == "position":
        return ".".join(["particles.spheres.0", *rest])
    if rest[0] == "material":
        return ".".join(["particles.materials.NAME", *rest[1:]])
    return ".".join(["particles.defaults", *rest])
