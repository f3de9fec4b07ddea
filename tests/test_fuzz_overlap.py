"""Property-based tests of the overlap search and the random source (issue 22): an O(N^2) oracle.

Generated sphere sets (sizes spread over up to five decades, periodic axes,
spheres at the faces, identical centres, pairs placed a hair inside, at or a
hair outside contact) through the size-class search of
workflow/scene/neighbours.py, compared with a brute-force loop over every
pair by minimum image:

- ``first_overlaps`` finds an overlap exactly when the oracle does, and each
  pair it returns overlaps (its gap is the oracle's);
- ``close_pairs`` returns exactly the oracle's pairs below the cutoff, once each;
- the random source's spheres (count, box, spread, periodic axes drawn) lie in
  the box and overlap nowhere by the oracle, or it refuses in its one sentence.

Budget: the hypothesis profile (tests/conftest.py: ``ci`` 60 examples each,
derandomised; ``long`` 3000 via benchmarks/fuzz.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from workflow.scene.generators import random_spheres
from workflow.scene.neighbours import close_pairs, first_overlaps

pytestmark = pytest.mark.fuzz

BOX = np.array([1.0, 0.7, 1.3])


def oracle_gaps(points: np.ndarray, radius: np.ndarray, period: np.ndarray) -> np.ndarray:
    """(N, N) gaps ``|x_j - x_i| - (r_i + r_j)`` by minimum image, every pair (the diagonal inf)."""
    delta = points[None, :, :] - points[:, None, :]
    wrapped = np.where(period > 0, delta - period * np.round(delta / np.where(period > 0, period, 1.0)), delta)
    gap = np.linalg.norm(wrapped, axis=2) - (radius[:, None] + radius[None, :])
    np.fill_diagonal(gap, np.inf)
    return gap


@st.composite
def sphere_sets(draw):
    count = draw(st.integers(2, 40))
    decades = draw(st.floats(0.0, 5.0))
    scale = draw(st.sampled_from([0.3, 0.05, 0.005]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    period = np.where(np.array(draw(st.lists(st.booleans(), min_size=3, max_size=3))), BOX, 0.0)
    points = rng.uniform(0.0, 1.0, (count, 3)) * BOX
    radius = scale * 10.0 ** rng.uniform(-decades, 0.0, count)
    for _ in range(draw(st.integers(0, 4))):  # a pair a hair inside, at or outside contact
        a, b = rng.choice(count, 2, replace=False)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        hair = draw(st.sampled_from([-1e-6, -2e-9, -5e-10, 0.0, 5e-10, 2e-9, 1e-6]))
        points[b] = points[a] + direction * (radius[a] + radius[b]) * (1.0 + hair)
    if draw(st.booleans()):  # two at one centre
        points[-1] = points[0]
    if draw(st.booleans()):  # one at a face: periodic axes wrap it
        points[0, draw(st.integers(0, 2))] = 0.0
    points = np.where(period > 0, np.mod(points, np.where(period > 0, period, 1.0)), points)
    event(f"periodic axes: {int((period > 0).sum())}")
    return points, radius, period


@given(sphere_sets(), st.sampled_from([0.0, 1e-9, 1e-6, -0.01]))
def test_first_overlaps_agrees_with_the_pairwise_oracle(spheres, tolerance):
    points, radius, period = spheres
    gap = oracle_gaps(points, radius, period)
    contact = radius[:, None] + radius[None, :]
    overlapping = gap < -tolerance * contact
    i, j, found = first_overlaps(points, radius, np.zeros(3), period, tolerance)
    event("overlap" if overlapping.any() else "apart")
    assert bool(len(i)) == bool(overlapping.any())
    assert np.all(overlapping[i, j])
    np.testing.assert_allclose(found, gap[i, j], rtol=0, atol=1e-12)


@given(sphere_sets(), st.floats(1e-4, 0.8))
def test_close_pairs_agree_with_the_pairwise_oracle(spheres, cutoff):
    points, _, period = spheres
    distance = oracle_gaps(points, np.zeros(len(points)), period)
    expected = {(int(a), int(b)) for a, b in zip(*np.nonzero(distance < cutoff)) if a < b}
    i, j, found = close_pairs(points, cutoff, np.zeros(3), period)
    pairs = list(zip(i.tolist(), j.tolist()))
    assert len(pairs) == len(set(pairs)) and set(pairs) == expected
    np.testing.assert_allclose(found, distance[i, j], rtol=0, atol=1e-12)


@given(
    st.integers(1, 60), st.floats(0.0, 1.5), st.floats(0.01, 0.2), st.lists(st.booleans(), min_size=3, max_size=3),
    st.integers(0, 2**32 - 1),
)
def test_random_spheres_lie_in_the_box_apart_by_the_oracle(count, decades, largest, periodic, seed):
    periodic = np.array(periodic)
    low, high = np.array([0.0, -0.1, 0.2]), np.array([1.0, 0.6, 1.5])
    diameter_range = (largest * 10.0**-decades, largest)
    try:
        centres, diameters = random_spheres(low, high, periodic, None, count, None, diameter_range, seed, 10**5)
    except ValueError as error:
        assert str(error).startswith("an arrangement random addition can reach: placed ")
        event("refused")
        return
    assert len(diameters) == count and np.all((diameters >= diameter_range[0]) & (diameters <= largest))
    radius = 0.5 * diameters[:, None]
    inside = np.where(periodic, (centres >= low) & (centres <= high),
                      (centres - radius >= low) & (centres + radius <= high))
    assert inside.all()
    gap = oracle_gaps(centres - low, 0.5 * diameters, np.where(periodic, high - low, 0.0))
    assert gap.min() >= 0.0
