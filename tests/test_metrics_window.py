"""The metrics' time average: each particles.h5 row weighted by the time it stands for."""

from __future__ import annotations

import numpy as np

from workflow.metrics import _window_mean


def test_rows_every_few_steps_and_the_last_one_are_weighted_by_their_spacing():
    # rows every 3 steps of 0.1 s, and the final step written as well (run.output_every 3)
    times = np.array([0.3, 0.6, 0.9, 1.0])
    values = np.array([[1.0], [2.0], [4.0], [10.0]])
    window = slice(1, 4)  # the caller passes the window's rows
    mean = _window_mean(values[window], {"time": times, "time_step": np.full(4, 0.1)}, window)
    # 0.3 s at 2, 0.3 s at 4, 0.1 s at 10 (a plain mean of the rows would give 5.33)
    np.testing.assert_allclose(mean, [(0.3 * 2 + 0.3 * 4 + 0.1 * 10) / 0.7])


def test_equal_spacing_is_the_plain_mean():
    times = np.arange(1, 6) * 0.2
    values = np.arange(5.0)[:, None]
    np.testing.assert_allclose(_window_mean(values[2:5], {"time": times}, slice(2, 5)), [3.0])


def test_adaptive_steps_with_a_row_each_step():
    dt = np.array([0.1, 0.2, 0.4])
    values = np.array([[1.0], [2.0], [3.0]])
    mean = _window_mean(values, {"time": np.cumsum(dt), "time_step": dt}, slice(0, 3))
    np.testing.assert_allclose(mean, [(0.1 * 1 + 0.2 * 2 + 0.4 * 3) / 0.7])
