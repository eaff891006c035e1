"""The local-clustering tables behind the GLRT scan's false-alarm approximation."""

import math

import numpy as np
import pytest
from scipy import stats

from detectors import _siegmund as sg


def test_g_sequence_matches_simulated_walk():
    # g_j = P(y + V_i < 0 for i = 1..j), y ~ Exp(1), V a N(-x^2/2, x^2) random walk
    x, reps = 1.0, 200_000
    rng = np.random.default_rng(0)
    w = rng.exponential(size=reps)
    alive = np.ones(reps, dtype=bool)
    g = sg.g_sequence(x, 8)
    for j in range(1, 9):
        w += rng.normal(-0.5 * x * x, x, size=reps)
        alive &= w < 0
        k = int(alive.sum())
        lo, hi = stats.binom.interval(0.999, reps, g[j])
        assert lo <= k <= hi, (j, k / reps, g[j])


def test_g_sequence_tends_to_siegmund_nu():
    for x in (0.5, 1.0, 2.0):
        g = sg.g_sequence(x, int(60 / x**2))
        assert g[-1] == pytest.approx(sg.g_inf_series(x), rel=2e-3)


def test_small_x_expansion_of_nu():
    for x in (0.01, 0.03):
        series = sg.g_inf_series(x)
        assert sg.g_inf(np.array([x]))[0] == pytest.approx(series, rel=1e-6)
    # and the interpolated table agrees with the series in between
    xs = np.array([0.05, 0.3, 1.7, 9.0])
    np.testing.assert_allclose(sg.g_inf(xs), [sg.g_inf_series(float(v)) for v in xs], rtol=1e-4)


@pytest.mark.parametrize("row", [18, 24, 29])
def test_stored_table_rows_recompute(row):
    table = np.array([float(v) for v in sg._B_TABLE.split()]).reshape(sg.X_GRID.size, -1)
    fresh = sg.endpoint_excess_row(float(sg.X_GRID[row]))
    np.testing.assert_allclose(fresh, table[row], atol=2e-6)


def test_endpoint_excess_limits():
    # one candidate: the start itself is always a cluster start, excess 1 - g_inf
    x = 3.0
    assert sg.endpoint_excess(x, 1) == pytest.approx(1 - sg.g_inf_series(x), abs=5e-3)
    # long ranges, small x: DeLong's endpoint term, 2
    assert sg.endpoint_excess(0.001, 10**8) == pytest.approx(2.0, abs=0.05)
    assert math.isfinite(sg.endpoint_excess(20.0, 5))
