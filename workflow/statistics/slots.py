"""Solid concentration, particle velocity and flux density in slots along the wall-normal axis.

The domain is cut into slots by planes normal to the wall-normal axis, 0.1 D
high by default (the reference study's slots, Ji et al. 2013). Each sphere's
volume is cut analytically by the planes: the part of a sphere of radius r
centred at c below a plane at z is the spherical cap of height
h = clip(z − (c − r), 0, 2r),

    V_cap(h) = π h² (3r − h) / 3,

and the part inside the slot [z_k, z_k+1] is V_cap(h_k+1) − V_cap(h_k): exact,
with no sampling of the sphere. Along a periodic wall-normal axis a sphere
that crosses a face is counted with its images at c ± L (L the period: the
sphere diameter must not exceed it); along a non-periodic one the slots end at
the domain's faces, so whatever lay outside the domain is not counted (the
scene's checks keep spheres inside walls, so this is nothing for a run).

Per slot k, over the rows of a window weighted by the time each stands for
(:mod:`.particle_history`), with V_ik(t) the volume of sphere i in slot k,
A the plane's area and Δz_k the slot's height:

- ``concentration`` c_k = < Σ_i V_ik > / (A Δz_k), the solid volume fraction;
- ``mean_velocity`` u_p,k = < Σ_i V_ik u_i > / < Σ_i V_ik >, the solid phase's
  mean velocity (each sphere weighted by its volume in the slot and by time);
  NaN in a slot no solid ever entered;
- ``flux_density`` c_k u_p,k = < Σ_i V_ik u_i > / (A Δz_k), m/s, the solid
  volume flux per unit area through a plane normal to the flow, 0 where c = 0.

So defined, Σ_k c_k u_p,k Δz_k is exactly < Σ_i V_i u_i > / A, the particle
sum, when the slots hold the whole of every sphere (:mod:`.transport`
computes both, each its own way).

Vectorised over spheres and rows: :func:`slot_profiles` makes one pass per
slot a sphere spans (11 or 12 at 0.1 D), each over the (rows, spheres) arrays,
and scatters the volumes into their slots, so its cost does not grow with the
number of slots; :func:`sphere_slot_volumes` (the dense table, one pass per
plane) is its independent check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..run_record import History
from .particle_history import WindowLike, history_window, require, sphere_columns_of
from .particle_scene import ParticleScene

__all__ = [
    "SlotProfiles", "cap_volume_below", "slot_edges", "slot_profiles", "slot_statistics", "sphere_slot_volumes",
]


def slot_edges(low: float, high: float, height: float) -> np.ndarray:
    """Planes from ``low`` to ``high`` every ``height`` (m); the last slot is shorter when
    ``height`` does not divide the length (a remainder below 1e-9 of a slot is dropped)."""
    if not (math.isfinite(height) and height > 0):
        raise ValueError(f"slot_height: got {height}; accepted: a height > 0, m")
    if not high > low:
        raise ValueError(f"slots: got {low}:{high}; accepted: a range with its top above its bottom")
    count = math.floor((high - low) / height * (1 + 1e-12))
    edges = low + height * np.arange(count + 1)
    if high - edges[-1] > 1e-9 * height:
        edges = np.append(edges, high)
    edges[-1] = high
    return edges


def cap_volume_below(plane: np.ndarray | float, centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """The volume of each sphere (``centre`` coordinate along the axis, ``radius``; broadcast)
    below ``plane``: the spherical cap π h² (3r − h) / 3 of height h = clip(plane − c + r, 0, 2r)."""
    radius = np.asarray(radius, dtype=float)
    h = np.clip(np.asarray(plane, dtype=float) - np.asarray(centre, dtype=float) + radius, 0.0, 2.0 * radius)
    return np.pi * h * h * (3.0 * radius - h) / 3.0


def _wrapped(centre: np.ndarray, radius: np.ndarray, period: tuple[float, float]) -> np.ndarray:
    """The centres wrapped into [low, low + length); ValueError for a sphere wider than the period
    (two images would not suffice)."""
    low, length = period
    if np.any(2.0 * np.asarray(radius) > length):
        raise ValueError(
            f"periodic slots: got a sphere diameter {2.0 * float(np.max(radius)):.6g} m; "
            f"accepted: diameters up to the period {length:.6g} m"
        )
    return low + np.mod(centre - low, length)


def _images(centre: np.ndarray, radius: np.ndarray, period: tuple[float, float] | None) -> tuple[np.ndarray, ...]:
    """The centres to count: the sphere alone, or wrapped into the period and its two images."""
    if period is None:
        return (centre,)
    wrapped = _wrapped(centre, radius, period)
    return (wrapped - period[1], wrapped, wrapped + period[1])


def _below(plane: float, images: tuple[np.ndarray, ...], radius: np.ndarray) -> np.ndarray:
    total = cap_volume_below(plane, images[0], radius)
    for image in images[1:]:
        total = total + cap_volume_below(plane, image, radius)
    return total


def sphere_slot_volumes(
    centre: np.ndarray, radius: np.ndarray, edges: np.ndarray, period: tuple[float, float] | None = None
) -> np.ndarray:
    """The volume of each sphere in each slot, (..., slots), m³: ``centre`` (...) coordinates along
    the axis, ``radius`` (...) broadcast with them, ``edges`` (slots + 1) ascending; ``period``
    (low, length) for a periodic axis (its images wrapped), None for a bounded one."""
    centre = np.asarray(centre, dtype=float)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), centre.shape)
    images = _images(centre, radius, period)
    below = np.stack([_below(float(z), images, radius) for z in np.asarray(edges, dtype=float)], axis=-1)
    return np.diff(below, axis=-1)


@dataclass(frozen=True)
class SlotProfiles:
    """Slot profiles along the wall-normal axis (see the module doc): ``edges`` (slots + 1) and
    ``centres`` (slots) are coordinates along the axis, m; ``height`` Δz_k, m; ``plane_area`` m²;
    ``concentration`` (slots), 1; ``mean_velocity`` and ``flux_density`` (slots, 3), m/s, in x, y, z;
    ``solid_volume`` (slots) < Σ_i V_ik >, m³; ``duration`` the window's time, s."""

    edges: np.ndarray
    plane_area: float
    concentration: np.ndarray
    mean_velocity: np.ndarray
    flux_density: np.ndarray
    solid_volume: np.ndarray
    duration: float

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def height(self) -> np.ndarray:
        return np.diff(self.edges)


def slot_profiles(
    centre: np.ndarray,
    radius: np.ndarray,
    velocity: np.ndarray,
    edges: np.ndarray,
    plane_area: float,
    weight: np.ndarray | None = None,
    period: tuple[float, float] | None = None,
) -> SlotProfiles:
    """The time-averaged slot profiles of spheres with ``centre`` (rows, spheres) coordinates along
    the axis, ``radius`` (spheres), ``velocity`` (rows, spheres, 3), over the slots ``edges``;
    ``weight`` (rows) the time each row stands for (None: equal); ``period`` as in
    :func:`sphere_slot_volumes`."""
    centre = np.atleast_2d(np.asarray(centre, dtype=float))
    rows, spheres = centre.shape
    velocity = np.asarray(velocity, dtype=float).reshape(rows, spheres, 3)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (spheres,))[None, :]
    weight = np.ones(rows) if weight is None else np.asarray(weight, dtype=float).reshape(rows)
    if not (plane_area > 0 and weight.sum() > 0):
        raise ValueError(f"slot_profiles: got plane area {plane_area} and weights {weight.sum()}; accepted: both > 0")
    edges = np.asarray(edges, dtype=float)
    slots = edges.size - 1
    fraction = np.broadcast_to((weight / weight.sum())[:, None], centre.shape)
    radius = np.broadcast_to(radius, centre.shape)
    if period is None:
        planes, fold = edges, np.arange(slots)
    else:
        # Three periods of planes: the wrapped sphere (within half a period of the domain) lies inside.
        low, length = period
        centre = _wrapped(centre, radius, period)
        planes = np.concatenate([edges[:-1] - length, edges[:-1], edges + length])
        fold = np.tile(np.arange(slots), 3)
    count = planes.size - 1
    # Each sphere's slots run from the one holding its bottom to the one holding its top.
    first = np.clip(np.searchsorted(planes, centre - radius, side="right") - 1, 0, count - 1)
    last = np.clip(np.searchsorted(planes, centre + radius, side="right") - 1, 0, count - 1)
    solid = np.zeros(slots)
    momentum = np.zeros((slots, 3))
    for step in range(int((last - first).max()) + 1 if centre.size else 0):  # passes: slots a sphere spans
        k = first + step
        inside = k <= last
        kk = np.minimum(k, count - 1)
        volume = np.where(inside, cap_volume_below(planes[kk + 1], centre, radius)
                          - cap_volume_below(planes[kk], centre, radius), 0.0) * fraction
        target = fold[kk].ravel()
        solid += np.bincount(target, weights=volume.ravel(), minlength=slots)
        for c in range(3):
            momentum[:, c] += np.bincount(target, weights=(volume * velocity[..., c]).ravel(), minlength=slots)
    slot_volume = plane_area * np.diff(edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_velocity = np.where(solid[:, None] > 0, momentum / solid[:, None], np.nan)
    return SlotProfiles(
        edges=edges,
        plane_area=float(plane_area),
        concentration=solid / slot_volume,
        mean_velocity=mean_velocity,
        flux_density=momentum / slot_volume[:, None],
        solid_volume=solid,
        duration=float(weight.sum()),
    )


def slot_statistics(
    history: History,
    scene: ParticleScene,
    window: WindowLike = None,
    slot_height: float = 0.1,
    spheres: str = "all",
) -> SlotProfiles:
    """The slot profiles of a run: ``history`` (:func:`.read_particle_history`, or its arrays
    ``time``, ``radius``, ``position``, ``velocity``, and ``fixed`` for ``spheres="free"``) over the
    rows of ``window``, slots ``slot_height`` D high (D = ``scene.diameter``) from the domain's
    bottom to its top along ``scene.axis``. ``spheres``: ``all`` (default: the concentration is the
    whole bed's, fixed spheres included; they carry no flux) or ``free``."""
    require(history, ("time", "radius", "position", "velocity"), "slot_statistics")
    rows = history_window(history, window)
    columns = sphere_columns_of(history, spheres)
    axis = scene.axis
    position = np.asarray(history["position"])[rows.rows][:, columns]
    velocity = np.asarray(history["velocity"])[rows.rows][:, columns]
    low, high = float(scene.domain_min[axis]), float(scene.domain_max[axis])
    return slot_profiles(
        centre=position[:, :, axis],
        radius=np.asarray(history["radius"], dtype=float)[columns],
        velocity=velocity,
        edges=slot_edges(low, high, slot_height * scene.diameter),
        plane_area=scene.plane_area,
        weight=rows.weight,
        period=(low, high - low) if scene.periodic[axis] else None,
    )
