"""Hydrodynamic forces on the spheres against height, over the submerged weight G.

Each sample is one sphere at one row of the window: its drag F_D (the force
along the streamwise axis, +x) and lift F_L (along the wall-normal axis, up:
the study's y, our +z), both over its submerged weight

    G = (rho_p − rho_f) |g| V

(hydro_force holds the fluid's force only, no gravity or buoyancy:
``docs/outputs.md``), placed by the height of its centre above the domain's
bottom face. Samples are weighted by the time their row stands for
(:mod:`.particle_history`).

- Per height bin: the mean and the standard deviation (weighted, about the
  bin's mean) of F_D/G and F_L/G, and the samples counted; NaN in a bin with
  none.
- In a height band (the study's 0.25 < y/d < 0.35, d the depth): the mean
  and standard deviation of F_L/G, the PDF of the lift fluctuation
  (F_L − mean)/G (a histogram normalised so that it integrates to the share
  of samples inside its range, 1/G units), and P(F_L > G), the weighted share
  of samples whose lift exceeds their weight, with its binomial standard
  error sqrt(p (1 − p) / N_eff) (N_eff = (Σw)² / Σw², Kish's effective
  sample size). Successive rows of one sphere are correlated, so this error
  is a lower bound on the true sampling error of a run.

Which spheres (``spheres``): ``moving`` by default, the study's set: at each
row the free spheres whose speed exceeds 0.1 u_tau at that instant
(:func:`.entrainment.moving_spheres`, the entrainment statistics' one
definition), so a sample is a (row, sphere) pair; ``free``, every free sphere
at every row (the mobile layer, resting or not); ``all``, fixed ones too.
``moving`` needs a friction velocity: without one (no channel, no
``u_tau``) it falls back to ``free``, and a run with no free sphere (the
fixed-sphere scenes) to ``all``; :attr:`ForceStatistics.spheres` says which
set was used, ``requested`` which was asked for. Over ``moving`` the band
over every free sphere is kept beside it (``free_band``), labelled so. With
G = 0 for a counted sphere (no gravity, or rho_p = rho_f) the forces are
given in newtons instead (``unit`` ``N``) and P(F_L > G) is then P(F_L > 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..run_record import History
from .entrainment import MOVING_THRESHOLD, moving_spheres
from .particle_history import WindowLike, finite_or_none, history_window, require, sphere_columns_of
from .particle_scene import ParticleScene
from .slots import slot_edges

__all__ = [
    "FORCE_SPHERE_SETS", "ForceProfiles", "ForceStatistics", "LiftBand", "force_profiles", "force_sphere_set",
    "force_statistics", "lift_band", "submerged_weight",
]

FORCE_SPHERE_SETS = ("moving", "free", "all")
"""The sets the force statistics may count (module doc); the first is the default, the study's."""


def force_sphere_set(name: str, key: str = "spheres") -> str:
    """``name`` if it is one of ``FORCE_SPHERE_SETS``; ValueError in one line naming ``key`` otherwise."""
    if name not in FORCE_SPHERE_SETS:
        raise ValueError(f"{key}: got {name!r}; accepted: moving (the study's: free spheres faster than "
                         f"{MOVING_THRESHOLD:g} u_tau at that row), free or all")
    return name


def submerged_weight(radius: np.ndarray, particle_density: np.ndarray, fluid_density: float, g: float) -> np.ndarray:
    """G = (rho_p − rho_f) |g| 4/3 π r³ per sphere, N."""
    radius = np.asarray(radius, dtype=float)
    return (np.asarray(particle_density, dtype=float) - fluid_density) * g * 4.0 / 3.0 * np.pi * radius**3


def _weighted_mean_std(index: np.ndarray, values: np.ndarray, weight: np.ndarray, bins: int):
    total = np.bincount(index, weights=weight, minlength=bins)[:bins]
    counts = np.bincount(index, minlength=bins)[:bins]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(index, weights=weight * values, minlength=bins)[:bins] / total
        deviation = values - np.append(mean, np.nan)[index]
        variance = np.bincount(index, weights=weight * deviation**2, minlength=bins)[:bins] / total
    mean[counts == 0] = np.nan
    variance[counts == 0] = np.nan
    return counts, mean, np.sqrt(variance)


@dataclass(frozen=True)
class ForceProfiles:
    """Per height bin (``edges``, bins + 1, m above the bottom face): ``samples`` counted, the mean
    and standard deviation of drag and lift (in ``ForceStatistics.unit``), NaN where no sample."""

    edges: np.ndarray
    samples: np.ndarray
    drag_mean: np.ndarray
    drag_std: np.ndarray
    lift_mean: np.ndarray
    lift_std: np.ndarray

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])


def force_profiles(
    height: np.ndarray, drag: np.ndarray, lift: np.ndarray, edges: np.ndarray, weight: np.ndarray | None = None
) -> ForceProfiles:
    """Bin samples (``height``, ``drag``, ``lift`` of one shape, ``weight`` broadcast with them;
    None: equal) by height into ``edges`` (ascending; samples outside are dropped)."""
    shape = np.shape(height)
    height = np.asarray(height, dtype=float).ravel()
    drag = np.asarray(drag, dtype=float).ravel()
    lift = np.asarray(lift, dtype=float).ravel()
    weight = np.ones_like(height) if weight is None else np.broadcast_to(weight, shape).ravel().astype(float)
    edges = np.asarray(edges, dtype=float)
    bins = edges.size - 1
    index = np.searchsorted(edges, height, side="right") - 1
    index[height == edges[-1]] = bins - 1  # the top edge closes the last bin
    inside = (index >= 0) & (index < bins)
    index, drag, lift, weight = index[inside], drag[inside], lift[inside], weight[inside]
    samples, drag_mean, drag_std = _weighted_mean_std(index, drag, weight, bins)
    _, lift_mean, lift_std = _weighted_mean_std(index, lift, weight, bins)
    return ForceProfiles(edges=edges, samples=samples, drag_mean=drag_mean, drag_std=drag_std,
                         lift_mean=lift_mean, lift_std=lift_std)


@dataclass(frozen=True)
class LiftBand:
    """Lift statistics of the samples whose centre lies in (``low``, ``high``) m above the bottom
    face: ``samples``, ``mean``, ``std``, ``exceedance`` P(F_L > G) and its binomial
    ``exceedance_standard_error``, the PDF of the fluctuation (F_L − mean) (``pdf_edges``,
    ``pdf_density``); in ``ForceStatistics.unit``. NaN (and empty PDF values 0) with no sample."""

    low: float
    high: float
    samples: int
    mean: float
    std: float
    exceedance: float
    exceedance_standard_error: float
    pdf_edges: np.ndarray
    pdf_density: np.ndarray


def lift_band(
    height: np.ndarray,
    lift: np.ndarray,
    band: tuple[float, float],
    weight: np.ndarray | None = None,
    threshold: float = 1.0,
    pdf_bins: int = 40,
    pdf_range: float = 5.0,
) -> LiftBand:
    """Lift statistics in ``band`` (low, high: heights strictly between), P(lift > ``threshold``),
    the PDF over ``pdf_bins`` bins across ± ``pdf_range`` standard deviations about the mean."""
    low, high = float(band[0]), float(band[1])
    if not high > low:
        raise ValueError(f"band: got {low}:{high}; accepted: a band with its top above its bottom")
    if pdf_bins < 1 or not pdf_range > 0:
        raise ValueError(f"pdf: got {pdf_bins} bins over {pdf_range} std; accepted: >= 1 bins over > 0 std")
    shape = np.shape(height)
    height = np.asarray(height, dtype=float).ravel()
    lift = np.asarray(lift, dtype=float).ravel()
    weight = np.ones_like(height) if weight is None else np.broadcast_to(weight, shape).ravel().astype(float)
    inside = (height > low) & (height < high)
    values, w = lift[inside], weight[inside]
    if values.size == 0:
        nan = float("nan")
        edges = np.linspace(-pdf_range, pdf_range, pdf_bins + 1)
        return LiftBand(low, high, 0, nan, nan, nan, nan, edges, np.zeros(pdf_bins))
    total = w.sum()
    mean = float(w @ values / total)
    std = float(np.sqrt(w @ (values - mean) ** 2 / total))
    p = float(w[values > threshold].sum() / total)
    effective = total**2 / float(w @ w)
    half = pdf_range * std if std > 0 else 1.0
    edges = np.linspace(-half, half, pdf_bins + 1)
    counts, _ = np.histogram(values - mean, bins=edges, weights=w)
    return LiftBand(
        low=low, high=high, samples=int(values.size), mean=mean, std=std, exceedance=p,
        exceedance_standard_error=float(np.sqrt(p * (1.0 - p) / effective)),
        pdf_edges=edges, pdf_density=counts / (total * np.diff(edges)),
    )


@dataclass(frozen=True)
class ForceStatistics:
    """The force statistics of a run: ``unit`` (``G``: forces over each sphere's submerged weight;
    ``N``: newtons, when G = 0), ``spheres`` (the set counted: ``moving``, ``free`` or ``all``) and
    the set ``requested``, the speed ``threshold`` (m/s) a moving sphere exceeds (None for the other
    sets), the height ``profiles`` and the lift ``band``, the band over every free sphere
    ``free_band`` (over ``moving`` only, else None), over the window (``start``, ``end``, s; ``rows``)."""

    unit: str
    spheres: str
    requested: str
    threshold: float | None
    profiles: ForceProfiles
    band: LiftBand
    free_band: LiftBand | None
    start: float
    end: float
    rows: int

    def scalars(self) -> dict[str, float | str | None]:
        """The scalars for ``stats.json`` (None where not finite), in ``force_unit``: the set
        (``force_spheres``, ``force_spheres_requested``, ``force_moving_threshold`` m/s); the band's
        ``lift_band_mean``, ``lift_band_std``, ``lift_exceeds_weight_probability`` P(F_L > G) and its
        ``..._error``, ``lift_band_samples``; the same over every free sphere (``lift_band_free_mean``,
        ``lift_band_free_std``, ``lift_exceeds_weight_probability_free``, ``lift_band_free_samples``:
        None unless the set is ``moving``); the profile's largest mean drag ``drag_mean_peak`` and its
        bin centre's height ``drag_mean_peak_height`` (m above the bottom face)."""
        drag = self.profiles.drag_mean
        peak = int(np.nanargmax(drag)) if np.isfinite(drag).any() else None
        free = self.free_band
        return {
            "force_unit": self.unit,
            "force_spheres": self.spheres,
            "force_spheres_requested": self.requested,
            "force_moving_threshold": self.threshold,
            "lift_band_mean": finite_or_none(self.band.mean),
            "lift_band_std": finite_or_none(self.band.std),
            "lift_exceeds_weight_probability": finite_or_none(self.band.exceedance),
            "lift_exceeds_weight_probability_error": finite_or_none(self.band.exceedance_standard_error),
            "lift_band_samples": self.band.samples,
            "lift_band_free_mean": None if free is None else finite_or_none(free.mean),
            "lift_band_free_std": None if free is None else finite_or_none(free.std),
            "lift_exceeds_weight_probability_free": None if free is None else finite_or_none(free.exceedance),
            "lift_band_free_samples": None if free is None else free.samples,
            "drag_mean_peak": None if peak is None else finite_or_none(drag[peak]),
            "drag_mean_peak_height": None if peak is None else float(self.profiles.centres[peak]),
        }


def force_statistics(
    history: History,
    scene: ParticleScene,
    window: WindowLike = None,
    bin_height: float = 0.1,
    band: tuple[float, float] = (0.25, 0.35),
    spheres: str = "moving",
    pdf_bins: int = 40,
    pdf_range: float = 5.0,
    u_tau: float | None = None,
    threshold: float = MOVING_THRESHOLD,
) -> ForceStatistics:
    """The force statistics of a run (``history``: ``time``, ``radius``, ``position``,
    ``hydro_force``, ``velocity`` for ``moving``, and ``fixed``, ``density`` where known) over
    ``window``: bins ``bin_height`` D high over the depth (the slots' 0.1 D by default, so the
    profile lines up with the concentration), the lift band ``band`` in units of the depth d (the
    study's 0.25 < y/d < 0.35), ``spheres`` ``moving`` (default: speed above ``threshold``
    ``u_tau``, u_tau default ``scene.u_tau``), ``free`` or ``all``, with the fallbacks of the
    module doc. Vectorised over rows x spheres."""
    requested = force_sphere_set(spheres)
    require(history, ("time", "radius", "position", "hydro_force"), "force_statistics")
    u_tau = scene.u_tau if u_tau is None else u_tau
    used = requested
    if used == "moving" and (u_tau is None or not (np.isfinite(u_tau) and u_tau > 0)):
        used = "free"
    rows = history_window(history, window)
    columns = sphere_columns_of(history, "all" if used == "all" else "free")
    if columns.size == 0:
        columns, used = sphere_columns_of(history, "all"), "all"
    count = len(np.asarray(history["radius"]))
    radius = np.asarray(history["radius"], dtype=float)[columns]
    weight_n = submerged_weight(radius, scene.densities(history, count)[columns], scene.fluid_density, scene.g)
    unit = "G" if np.all(weight_n > 0) else "N"
    scale = weight_n if unit == "G" else np.ones_like(weight_n)
    force = np.asarray(history["hydro_force"])[rows.rows][:, columns]
    drag = force[:, :, scene.streamwise] / scale
    lift = force[:, :, scene.axis] / scale
    bottom, depth = float(scene.domain_min[scene.axis]), scene.depth
    height = np.asarray(history["position"])[rows.rows][:, columns, scene.axis] - bottom
    weight = np.broadcast_to(rows.weight[:, None], height.shape)
    limits = (band[0] * depth, band[1] * depth)
    exceeds = 1.0 if unit == "G" else 0.0

    def counted(mask: np.ndarray | None, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
        """The (row, sphere) samples of ``mask`` (None: every one), flat."""
        return arrays if mask is None else tuple(a[mask] for a in arrays)

    def band_of(mask: np.ndarray | None) -> LiftBand:
        h, f, w = counted(mask, height, lift, weight)
        return lift_band(h, f, limits, w, threshold=exceeds, pdf_bins=pdf_bins, pdf_range=pdf_range)

    moving, speed, free_band = None, None, None
    if used == "moving":
        require(history, ("velocity",), "force_statistics over the moving spheres")
        moving = moving_spheres(np.asarray(history["velocity"])[rows.rows][:, columns], u_tau, threshold)
        speed = threshold * u_tau
        free_band = band_of(None)
    h, fd, fl, w = counted(moving, height, drag, lift, weight)
    profiles = force_profiles(h, fd, fl, slot_edges(0.0, depth, bin_height * scene.diameter), w)
    return ForceStatistics(unit=unit, spheres=used, requested=requested, threshold=speed, profiles=profiles,
                           band=band_of(moving), free_band=free_band, start=rows.start, end=rows.end,
                           rows=int(rows.rows.size))
