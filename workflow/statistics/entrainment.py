"""Entrainment: spheres set moving from rest, their clusters, and the fluid's quadrant before each.

Definitions (the reference study's where it gives one, Ji et al. 2013; ours, said so, otherwise):

- **Moving**: a sphere moves at a row when its speed |u_p| exceeds the
  threshold, 0.1 u_tau by default (the study's).
- **Entrainment event**: a sphere at rest at row n − 1 and moving at row n,
  after a rest of at least ``min_rest`` (the time its rest rows stand for,
  :mod:`.particle_history`; default 0: every rest-to-motion transition, the
  study's), whose motion from row n on (the episode: the rows until it rests
  again) takes its centre at least ``min_displacement`` D from where it
  rested at row n − 1 (its ``reach``; default ``MIN_DISPLACEMENT`` = 0.5 D,
  ours: a grain leaving its pocket over the neighbour it pivots on travels
  about D (π/2 − α), 0.52 D at a pivot angle α of 60°; 0 counts every
  transition, the study's literal rule). On a real bed (``ji2013-mini``,
  ``docs/statistics-particles.md``) grains rock at their contacts across
  0.1 u_tau thousands of times without leaving their pockets: 3146
  transitions, 72 of them reaching 0.5 D. Distances take the minimum image
  along periodic axes. A rest begun before the window is counted from the
  window's first row; the window's first row cannot hold an event (no row
  before it).
- **Clusters**: two events are linked when they lie within ``cluster_time``
  of each other and their spheres' centres (each at its own event) within
  ``cluster_distance`` (default 2 D; minimum image along periodic axes); the
  clusters are the connected components of these links (close pairs by the
  project's cell list within time slabs, then roots hooked under the smaller
  one and pointer jumping over numpy arrays; scipy is not a dependency). Two
  events of one sphere are not linked directly. Default ``cluster_time``:
  1 D/u_tau (ours, the sphere-scale time unit).
- **Quadrant** of the probe velocity (the fluid at x_p + D ``ibm.probe_offset``,
  by default (−0.75, 0, 0.65) D: upstream and above the centre, as the study's
  probe): u' = u_probe − U(z_probe), w' = w_probe − W(z_probe), streamwise and
  wall-normal (the study's v'), with U, W the mean fluid velocity at the
  probe's height: a fluid profile passed in (``profiles.height``,
  ``profiles.mean_velocity`` of :mod:`.profiles`, or a callable), or else the
  mean of the probe velocities themselves over the window in bins of 0.1 D of
  probe height (a particle-conditioned mean: the fallback when no fluid
  profile is at hand). Q1 u' > 0, w' > 0; Q2 ejection u' < 0, w' > 0; Q3
  u' < 0, w' < 0; Q4 sweep u' > 0, w' < 0; 0 where the probe was not sampled
  (NaN). ``quadrant_at_event`` is that of row n; ``quadrant_before`` that of
  the time-weighted mean (u', w') over the rows from t(n) − ``lookback`` to
  t(n) (default 0.5 D/u_tau, ours: half the cluster time).
- **Sweeps and entrainment**: over the candidate samples (a sphere at rest
  at row n − 1 after ``min_rest``, with a sampled probe at row n), the
  probability of an event, P(E), and of an event given each quadrant of
  ``quadrant_before``, P(E | Qk); ``sweep_correlation`` = P(E | Q4) / P(E)
  (> 1: sweeps favour entrainment). ``fraction_preceded_by_sweep`` is the
  share of events (with a sampled probe) whose ``quadrant_before`` is Q4.
- **entrainment_probability**: the fraction of the counted spheres (the free
  ones by default) entrained at least once in the window, dimensionless;
  ``entrainment_rate`` the events per counted sphere per second.

Quantities undefined for the data (no event, no sampled probe) are NaN.
Vectorised over spheres and rows; clusters over the events.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..run_record import History
from ..scene.neighbours import close_pairs
from .particle_history import HistoryWindow, WindowLike, finite_or_none, history_window, require, sphere_columns_of
from .particle_scene import ParticleScene
from .slots import slot_edges

__all__ = [
    "MIN_DISPLACEMENT", "MOVING_THRESHOLD", "EntrainmentEvents", "EntrainmentStatistics", "MeanVelocity",
    "entrainment_events", "entrainment_statistics", "episode_reach", "event_clusters", "lookback_mean",
    "moving_spheres", "quadrant",
]

MOVING_THRESHOLD = 0.1
"""A sphere moves when its speed exceeds this many u_tau (Ji et al. 2013: "speed above 0.1 u_tau")."""
MIN_DISPLACEMENT = 0.5
"""An entrainment event's motion reaches at least this many D from its rest (ours: the module doc)."""

MeanVelocity = Callable[[np.ndarray], np.ndarray] | tuple[np.ndarray, np.ndarray]
"""The mean fluid velocity against height: a callable (heights (...) -> (..., 3) m/s), or the
profile (heights (m,), velocities (m, 3)), heights being coordinates along the wall-normal axis."""


def moving_spheres(velocity: np.ndarray, u_tau: float, threshold: float = MOVING_THRESHOLD) -> np.ndarray:
    """Which spheres move at which row: |u_p| > ``threshold`` ``u_tau``, (rows, spheres) bool from
    ``velocity`` (rows, spheres, 3) m/s. The one definition: entrainment and the force statistics' set."""
    return np.linalg.norm(np.asarray(velocity, dtype=float), axis=-1) > threshold * u_tau


def quadrant(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The quadrant (1..4, int8) of each (u', w'); 0 where either is not finite."""
    u, w = np.asarray(u, dtype=float), np.asarray(w, dtype=float)
    q = np.where(w > 0, np.where(u > 0, 1, 2), np.where(u > 0, 4, 3)).astype(np.int8)
    q[~(np.isfinite(u) & np.isfinite(w))] = 0
    return q


def lookback_mean(values: np.ndarray, time: np.ndarray, weight: np.ndarray, lookback: float) -> np.ndarray:
    """Per row n and column, the ``weight``-weighted mean of ``values`` (rows, ...) over the rows with
    t(n) − ``lookback`` <= t <= t(n), NaNs left out (NaN where every one is)."""
    values = np.asarray(values, dtype=float)
    time = np.asarray(time, dtype=float)
    shape = (-1,) + (1,) * (values.ndim - 1)
    finite = np.isfinite(values)
    w = np.asarray(weight, dtype=float).reshape(shape) * finite
    summed = np.cumsum(np.where(finite, values, 0.0) * w, axis=0)
    counted = np.cumsum(w, axis=0)
    slack = 1e-9 * max(float(np.abs(time).max()), 1e-300)
    first = np.searchsorted(time, time - lookback - slack, side="left")
    zero = np.zeros((1,) + values.shape[1:])
    before_sum = np.concatenate([zero, summed])[first]
    before_count = np.concatenate([zero, counted])[first]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (summed - before_sum) / (counted - before_count)
    mean[~((counted - before_count) > 0)] = np.nan
    return mean


def entrainment_events(
    moving: np.ndarray, weight: np.ndarray, min_rest: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From ``moving`` (rows, spheres) and the rows' ``weight`` (s): ``candidate`` (rows, spheres),
    a sphere at rest at the row before for at least ``min_rest`` s; ``event`` = candidate and
    moving; ``rest`` (rows, spheres) the rest's duration before the row, s (0 where moving before)."""
    moving = np.asarray(moving, dtype=bool)
    rows, spheres = moving.shape
    weight = np.asarray(weight, dtype=float).reshape(rows)
    index = np.arange(rows)[:, None]
    last_moving = np.maximum.accumulate(np.where(moving, index, -1), axis=0)  # (rows, spheres)
    elapsed = np.concatenate([[0.0], np.cumsum(weight)])  # elapsed[k]: the time rows 0..k-1 stand for
    rest = np.zeros((rows, spheres))
    # At row n the rest covers rows last_moving[n-1] + 1 .. n-1.
    rest[1:] = elapsed[1:rows, None] - elapsed[last_moving[:-1] + 1]
    candidate = np.zeros((rows, spheres), dtype=bool)
    slack = 1e-9 * max(float(elapsed[-1]), 1e-300)
    candidate[1:] = ~moving[:-1] & (rest[1:] >= min_rest - slack)
    return candidate, candidate & moving, rest


def episode_reach(moving: np.ndarray, position: np.ndarray, period: np.ndarray | None = None) -> np.ndarray:
    """(rows, spheres): at a row n where a sphere starts moving (moving at n, at rest at n − 1), the
    largest distance (m) its centre reaches from its position at row n − 1 over the episode (rows n
    onwards while it moves); 0 elsewhere. ``position`` (rows, spheres, 3) m; minimum image along the
    axes where ``period`` (3,) is > 0. Vectorised over the moving rows (no loop over spheres or events)."""
    moving = np.asarray(moving, dtype=bool)
    rows, spheres = moving.shape
    reach = np.zeros(rows * spheres)
    if rows < 2:
        return reach.reshape(rows, spheres)
    index = np.arange(rows)[:, None]
    anchor = np.maximum.accumulate(np.where(moving, -1, index), axis=0)  # the last rest row at or before n
    row, column = np.nonzero(moving & (anchor >= 0))
    start = anchor[row, column]
    step = np.asarray(position, dtype=float)[row, column] - np.asarray(position, dtype=float)[start, column]
    if period is not None:
        period = np.asarray(period, dtype=float)
        wrap = period > 0
        step[:, wrap] -= period[wrap] * np.round(step[:, wrap] / period[wrap])
    # One episode, one key: its rest row; the reach is filed under the episode's first moving row.
    np.maximum.at(reach, (start + 1) * spheres + column, np.linalg.norm(step, axis=1))
    return reach.reshape(rows, spheres)


def _linked_pairs(
    t: np.ndarray, x: np.ndarray, s: np.ndarray, max_time: float, max_distance: float, period: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (a < b) of events sorted by time ``t`` linked within ``max_time`` and ``max_distance``, of
    different spheres: events cut into time slabs ``max_time`` wide, each slab and the next searched by
    the project's cell list (``workflow.scene.neighbours.close_pairs``), so the work follows the close
    pairs, not the pairs in time alone. The loop is over slabs, not events."""
    period = np.zeros(3) if period is None else np.asarray(period, dtype=float)
    periodic = period > 0
    x = np.where(periodic, np.mod(x, np.where(periodic, period, 1.0)), x)
    low = np.where(periodic, 0.0, x.min(axis=0))
    if max_time > 0:
        slab = np.floor((t - t[0]) / max_time * (1 - 1e-12)).astype(np.int64)
    else:
        slab = np.unique(t, return_inverse=True)[1].astype(np.int64)
    ids, first = np.unique(slab, return_index=True)
    bounds = np.append(first, t.size)
    found_a, found_b = [], []
    for k, slab_id in enumerate(ids):
        # This slab and, with max_time > 0, the next one when it is the adjacent slab.
        stop = bounds[k + 2] if max_time > 0 and k + 1 < ids.size and ids[k + 1] == slab_id + 1 else bounds[k + 1]
        members = np.arange(bounds[k], stop)
        if members.size < 2:
            continue
        i, j, _ = close_pairs(x[members], max_distance * (1 + 1e-12), low, period)
        i, j = members[i], members[j]
        i, j = np.minimum(i, j), np.maximum(i, j)
        keep = (i < bounds[k + 1]) & (t[j] - t[i] <= max_time * (1 + 1e-12) + 1e-300) & (s[i] != s[j])
        found_a.append(i[keep])
        found_b.append(j[keep])
    if not found_a:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(found_a), np.concatenate(found_b)


def event_clusters(
    time: np.ndarray, position: np.ndarray, sphere: np.ndarray, max_time: float, max_distance: float,
    period: np.ndarray | None = None,
) -> np.ndarray:
    """Cluster labels (0..C−1, by first event) of events at ``time`` (E,), ``position`` (E, 3), of
    spheres ``sphere`` (E,): linked within ``max_time`` and ``max_distance`` (minimum image where
    ``period`` (3,) is > 0), connected components of the links; one sphere's events not linked directly."""
    time = np.asarray(time, dtype=float)
    count = time.size
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(time, kind="stable")
    t, x, s = time[order], np.asarray(position, dtype=float)[order], np.asarray(sphere)[order]
    a, b = _linked_pairs(t, x, s, max_time, max_distance, period)
    parent = np.arange(count)
    while True:
        root_a, root_b = parent[a], parent[b]
        differ = root_a != root_b
        if not differ.any():
            break
        # Hook each larger root under the smallest root it is linked to (parent[k] <= k always: a forest).
        np.minimum.at(parent, np.maximum(root_a, root_b)[differ], np.minimum(root_a, root_b)[differ])
        while True:  # pointer jumping: every event straight to its root
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    _, labels_sorted = np.unique(parent, return_inverse=True)
    labels = np.empty(count, dtype=np.int64)
    labels[order] = labels_sorted
    return labels


@dataclass(frozen=True)
class EntrainmentEvents:
    """One entry per event: ``row`` (the history's row), ``time`` (s), ``column`` (the sphere's
    column in the history) and ``id``, ``position`` (E, 3) m, ``rest_duration`` (s), ``reach`` (m: the
    farthest the centre got from its rest in the episode, :func:`episode_reach`), ``u_fluctuation``
    and ``w_fluctuation`` at the event row (m/s), ``quadrant_at_event``, ``quadrant_before``,
    ``cluster`` (label)."""

    row: np.ndarray
    time: np.ndarray
    column: np.ndarray
    id: np.ndarray
    position: np.ndarray
    rest_duration: np.ndarray
    reach: np.ndarray
    u_fluctuation: np.ndarray
    w_fluctuation: np.ndarray
    quadrant_at_event: np.ndarray
    quadrant_before: np.ndarray
    cluster: np.ndarray

    @property
    def count(self) -> int:
        return int(self.row.size)


@dataclass(frozen=True)
class EntrainmentStatistics:
    """The entrainment statistics of a run (the module doc defines each). ``threshold`` m/s,
    ``u_tau`` m/s, ``spheres`` (the set, ``free`` or ``all``) and ``sphere_count``; ``time`` and
    ``moving_fraction`` (rows of the window): the share of the counted spheres moving; ``events``;
    ``cluster_sizes`` (events per cluster); the probabilities; the parameters (s, m); the window."""

    threshold: float
    u_tau: float
    spheres: str
    sphere_count: int
    time: np.ndarray
    moving_fraction: np.ndarray
    events: EntrainmentEvents
    cluster_sizes: np.ndarray
    entrainment_probability: float
    entrainment_rate: float
    fraction_preceded_by_sweep: float
    quadrant_fractions: np.ndarray
    event_probability: float
    event_probability_given_quadrant: np.ndarray
    sweep_correlation: float
    min_rest: float
    min_displacement: float
    lookback: float
    cluster_time: float
    cluster_distance: float
    start: float
    end: float
    rows: int

    def scalars(self) -> dict[str, float | int | None]:
        """The scalars for ``stats.json`` (None where not finite): ``entrainment_probability``,
        ``entrainment_rate`` (1/s), ``entrainment_events``, ``entrainment_clusters``,
        ``largest_cluster``, ``fraction_preceded_by_sweep``, ``sweep_correlation``,
        ``event_probability``, ``moving_fraction`` (its time mean), ``moving_threshold`` (m/s),
        ``entrainment_min_rest`` (s) and ``entrainment_min_displacement`` (m): an event's criteria."""
        return {
            "entrainment_probability": finite_or_none(self.entrainment_probability),
            "entrainment_rate": finite_or_none(self.entrainment_rate),
            "entrainment_events": self.events.count,
            "entrainment_clusters": int(self.cluster_sizes.size),
            "largest_cluster": int(self.cluster_sizes.max()) if self.cluster_sizes.size else 0,
            "fraction_preceded_by_sweep": finite_or_none(self.fraction_preceded_by_sweep),
            "sweep_correlation": finite_or_none(self.sweep_correlation),
            "event_probability": finite_or_none(self.event_probability),
            "moving_fraction": finite_or_none(self.moving_fraction.mean()) if self.moving_fraction.size else None,
            "moving_threshold": float(self.threshold),
            "entrainment_min_rest": float(self.min_rest),
            "entrainment_min_displacement": float(self.min_displacement),
        }


def _mean_at(mean_velocity: MeanVelocity, height: np.ndarray) -> np.ndarray:
    if callable(mean_velocity):
        return np.asarray(mean_velocity(height), dtype=float).reshape(height.shape + (3,))
    heights, velocities = (np.asarray(v, dtype=float) for v in mean_velocity)
    order = np.argsort(heights)
    heights, velocities = heights[order], velocities.reshape(-1, 3)[order]
    return np.stack([np.interp(height, heights, velocities[:, c]) for c in range(3)], axis=-1)


def _probe_mean_profile(height: np.ndarray, probe: np.ndarray, weight: np.ndarray, edges: np.ndarray):
    """The time-weighted mean probe velocity in height bins (the fallback mean): (centres, (m, 3))."""
    h = height.ravel()
    v = probe.reshape(-1, 3)
    w = np.broadcast_to(weight[:, None], height.shape).ravel()
    ok = np.isfinite(h) & np.isfinite(v).all(axis=1)
    index = np.clip(np.searchsorted(edges, h[ok], side="right") - 1, 0, edges.size - 2)
    bins = edges.size - 1
    total = np.bincount(index, weights=w[ok], minlength=bins)
    sums = np.stack([np.bincount(index, weights=w[ok] * v[ok, c], minlength=bins) for c in range(3)], axis=-1)
    filled = total > 0
    if not filled.any():
        return np.array([0.0]), np.full((1, 3), np.nan)
    return 0.5 * (edges[1:] + edges[:-1])[filled], sums[filled] / total[filled, None]


def _ratio(numerator: float, denominator: float) -> float:
    return numerator / denominator if denominator > 0 else float("nan")


def entrainment_statistics(
    history: History,
    scene: ParticleScene,
    window: WindowLike = None,
    mean_fluid_velocity: MeanVelocity | None = None,
    u_tau: float | None = None,
    threshold: float = MOVING_THRESHOLD,
    min_rest: float = 0.0,
    min_displacement: float = MIN_DISPLACEMENT,
    lookback: float | None = None,
    cluster_time: float | None = None,
    cluster_distance: float = 2.0,
    spheres: str = "free",
) -> EntrainmentStatistics:
    """The entrainment statistics of a run (``history``: ``time``, ``radius``, ``position``,
    ``velocity``, ``probe_velocity``, ``fixed``; :func:`.read_particle_history`) over ``window``.

    ``u_tau`` m/s (default ``scene.u_tau``); ``threshold`` in u_tau (0.1); ``min_rest`` s (0);
    ``min_displacement`` in D (``MIN_DISPLACEMENT``, 0.5; 0: every rest-to-motion transition);
    ``lookback`` and ``cluster_time`` s (default 0.5 and 1 D/u_tau); ``cluster_distance`` in D (2);
    ``mean_fluid_velocity`` the fluid's mean against height (None: the probes' own mean);
    ``spheres`` ``free`` (default: only they can be entrained) or ``all``. ValueError in one line
    without a u_tau."""
    require(history, ("time", "radius", "position", "velocity", "probe_velocity"), "entrainment_statistics")
    u_tau = scene.u_tau if u_tau is None else u_tau
    if u_tau is None or not (np.isfinite(u_tau) and u_tau > 0):
        raise ValueError(
            f"u_tau: got {u_tau}; accepted: a friction velocity > 0, m/s (the scene's drive gives none: pass u_tau)"
        )
    diameter = scene.diameter
    time_scale = diameter / u_tau
    lookback = 0.5 * time_scale if lookback is None else lookback
    cluster_time = time_scale if cluster_time is None else cluster_time
    rows: HistoryWindow = history_window(history, window)
    columns = sphere_columns_of(history, spheres)
    axis, stream = scene.axis, scene.streamwise
    velocity = np.asarray(history["velocity"])[rows.rows][:, columns]
    position = np.asarray(history["position"])[rows.rows][:, columns]
    probe = np.asarray(history["probe_velocity"], dtype=float)[rows.rows][:, columns]
    radius = np.asarray(history["radius"], dtype=float)[columns]
    ids = np.asarray(history.get("id", np.arange(len(np.asarray(history["radius"])))))[columns]

    speed_threshold = threshold * u_tau
    moving = moving_spheres(velocity, u_tau, threshold)
    candidate, event, rest = entrainment_events(moving, rows.weight, min_rest)
    period = np.where(scene.periodic, scene.lengths, 0.0)
    reach = episode_reach(moving, position, period)
    event &= reach >= min_displacement * diameter * (1 - 1e-12)

    probe_height = position[:, :, axis] + 2.0 * radius[None, :] * scene.probe_offset[axis]
    if mean_fluid_velocity is None:
        edges = slot_edges(float(scene.domain_min[axis]), float(scene.domain_max[axis]), 0.1 * diameter)
        mean_fluid_velocity = _probe_mean_profile(probe_height, probe, rows.weight, edges)
    fluctuation = probe - _mean_at(mean_fluid_velocity, probe_height)
    u_prime, w_prime = fluctuation[:, :, stream], fluctuation[:, :, axis]
    q_now = quadrant(u_prime, w_prime)
    q_before = quadrant(lookback_mean(u_prime, rows.time, rows.weight, lookback),
                        lookback_mean(w_prime, rows.time, rows.weight, lookback))

    at_row, at_column = np.nonzero(event)
    order = np.lexsort((at_column, at_row))
    at_row, at_column = at_row[order], at_column[order]
    event_position = position[at_row, at_column]
    cluster = event_clusters(rows.time[at_row], event_position, at_column, cluster_time,
                             cluster_distance * diameter, period)
    events = EntrainmentEvents(
        row=rows.rows[at_row], time=rows.time[at_row], column=columns[at_column], id=ids[at_column],
        position=event_position, rest_duration=rest[at_row, at_column],
        reach=reach[at_row, at_column],
        u_fluctuation=u_prime[at_row, at_column], w_fluctuation=w_prime[at_row, at_column],
        quadrant_at_event=q_now[at_row, at_column], quadrant_before=q_before[at_row, at_column],
        cluster=cluster,
    )

    sampled = candidate & (q_before > 0)
    sampled_events = event & sampled
    event_probability = _ratio(float(sampled_events.sum()), float(sampled.sum()))
    given = np.array([_ratio(float((sampled_events & (q_before == k)).sum()), float((sampled & (q_before == k)).sum()))
                      for k in (1, 2, 3, 4)])
    sampled_quadrants = events.quadrant_before[events.quadrant_before > 0]
    fractions = np.array([_ratio(float((sampled_quadrants == k).sum()), float(sampled_quadrants.size))
                          for k in (1, 2, 3, 4)])
    count = int(columns.size)
    entrained = np.unique(at_column).size
    return EntrainmentStatistics(
        threshold=speed_threshold, u_tau=float(u_tau), spheres=spheres, sphere_count=count,
        time=rows.time, moving_fraction=moving.mean(axis=1) if count else np.zeros(rows.rows.size),
        events=events, cluster_sizes=np.bincount(cluster) if cluster.size else np.zeros(0, dtype=np.int64),
        entrainment_probability=_ratio(float(entrained), float(count)),
        entrainment_rate=_ratio(float(events.count), count * rows.duration),
        fraction_preceded_by_sweep=float(fractions[3]),
        quadrant_fractions=fractions,
        event_probability=event_probability,
        event_probability_given_quadrant=given,
        sweep_correlation=_ratio(float(given[3]), event_probability) if np.isfinite(given[3]) else float("nan"),
        min_rest=float(min_rest), min_displacement=float(min_displacement * diameter), lookback=float(lookback), cluster_time=float(cluster_time),
        cluster_distance=float(cluster_distance * diameter),
        start=rows.start, end=rows.end, rows=int(rows.rows.size),
    )
