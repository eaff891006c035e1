"""Compiled Page-Hinkley recursion, the one River's ``drift.PageHinkley`` runs (private).

Written from River's documented update (its running mean, the faded cumulative deviations
and their extremes, the test against ``threshold`` once ``min_instances`` samples are in),
with every floating-point operation in River's order, so the statistic and the alarms are
River's bit for bit (tests/detectors/test_peers.py compares them on random streams with
restarts). Compiled so that a calibration to a one-hour ARL0, which needs direct
simulation of ~1e10 samples because the statistic never forgets its start, takes seconds
of CPU rather than hours.

The state is one array ``[n, mean, sum_increase, sum_decrease, min_increase,
max_decrease, alarmed]``; the parameters ``[delta, alpha, threshold, min_instances, mode]``
with mode 0 both, 1 up, 2 down.
"""

from __future__ import annotations

import numba
import numpy as np

#: Length of the state array.
STATE_SIZE = 7


def fresh_state() -> np.ndarray:
    """The state River's ``PageHinkley`` starts from (and returns to after a drift)."""
    return np.array([0.0, 0.0, 0.0, 0.0, np.inf, -np.inf, 0.0])


@numba.njit(cache=True)
def page_hinkley_step(st, v, p):
    """One ``update``; returns (statistic, alarm). The statistic is 0 before min_instances."""
    if st[6] != 0.0:
        st[0] = 0.0
        st[1] = 0.0
        st[2] = 0.0
        st[3] = 0.0
        st[4] = np.inf
        st[5] = -np.inf
    st[0] = st[0] + 1.0
    st[1] = st[1] + (1.0 / st[0]) * (v - st[1])
    dev = v - st[1]
    st[2] = p[1] * st[2] + dev - p[0]
    st[3] = p[1] * st[3] + dev + p[0]
    if st[2] < st[4]:
        st[4] = st[2]
    if st[3] > st[5]:
        st[5] = st[3]
    stat = 0.0
    if st[0] >= p[3]:
        up = st[2] - st[4]
        down = st[5] - st[3]
        if p[4] == 1.0:
            stat = up
        elif p[4] == 2.0:
            stat = down
        else:
            stat = up if up >= down else down
    alarm = stat > p[2]
    st[6] = 1.0 if alarm else 0.0
    return stat, alarm


@numba.njit(cache=True)
def page_hinkley_process(x, st, p, stat, alarm):
    """``page_hinkley_step`` over a chunk, into ``stat`` and ``alarm``."""
    for t in range(x.shape[0]):
        s, a = page_hinkley_step(st, x[t], p)
        stat[t] = s
        alarm[t] = a
