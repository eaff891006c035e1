"""The field's own change detectors as registry detectors, to compare at equal ARL0.

Adapters around what a user would run instead of the GLRT family: River's Page-Hinkley test
and ADWIN (``river``), and FOCuS (``changepoint-online``). They follow the detector protocol
(:class:`detectors.Detector`), declare their threshold parameter and ``threshold_crossing``,
so :func:`detectors.calibrate_arl` and ``nhms benchmark --arl0`` calibrate and measure them
like the built-ins. They are registered as ``river_page_hinkley``, ``river_adwin`` and
``focus``; their packages come with the optional extra ``pip install "nhms[peers]"``, and
without it these names raise one ``ValueError`` naming the extra (this module itself
imports neither package until a detector creates its state).

All three read standardised samples (the benchmark feeds them ``z = (x - mu) / sigma``
from each run's training segment) and restart after every alarm (``restarts = True``): the
peer's state is created afresh, as River does after a detected drift.

``river_kswin`` is not offered: River's KSWIN runs a two-sample Kolmogorov-Smirnov test on
every sample (about 0.1 ms each), so one in-control hour at 1 kHz (3.6e6 samples) costs
minutes per run and a calibration to that ARL0 hours; its statistic, a p-value of a window
re-sampled at random, also depends on the threshold's alarms through River's resets.
"""

from __future__ import annotations

import functools
import importlib
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _page_hinkley_kernels as _ph
from ._checks import integer, positive, threshold
from .base import Detector

__all__ = ["FOCuS", "RiverADWIN", "RiverPageHinkley", "require"]

#: The import each registered peer needs, and the distribution that provides it.
_NEEDS = {
    "river_page_hinkley": ("river", "river"),
    "river_adwin": ("river", "river"),
    "focus": ("changepoint_online", "changepoint-online"),
}


def require(name: str) -> Any:
    """Import the package the peer detector ``name`` needs and return it.

    Raises
    ------
    ValueError
        If ``name`` is not a peer detector, or its package is not installed (one line
        naming the extra that installs it).
    """
    if name not in _NEEDS:
        raise ValueError(f"no peer detector named {name!r}; peers: {', '.join(sorted(_NEEDS))}")
    module, dist = _NEEDS[name]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ValueError(
            f"detector {name!r} needs the package {dist!r}, which is not installed: "
            'pip install "nhms[peers]"'
        ) from None


def _mode(value: Any, name: str, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


class _Peer(Detector):
    """Shared loop: ``_advance(v, state) -> statistic``; alarm when it exceeds the threshold."""

    restarts = True
    threshold_crossing = True

    def _fresh(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    def _advance(self, v: float, state: dict[str, Any]) -> float:
        raise NotImplementedError

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        if state["alarmed"]:
            self._fresh(state)
        s = self._advance(v, state)
        alarm = s > state["h"]
        state["alarmed"] = alarm
        return s, alarm

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.zeros(x.shape[0], dtype=bool)
        step = self.process_sample
        for i, v in enumerate(x.tolist()):
            stat[i], alarm[i] = step(v, state)
        return stat, alarm


class RiverPageHinkley(_Peer):
    """River's ``drift.PageHinkley`` (registered as ``river_page_hinkley``).

    Parameters
    ----------
    threshold : float
        Page-Hinkley's lambda: the alarm threshold on the cumulative deviation from the
        running (faded) mean, in units of the input (standardised: standard deviations).
        ``inf`` never alarms.
    delta : float
        Magnitude of change tolerated per sample (River's default 0.005).
    min_instances : int
        Samples before the test may alarm (River's default 30).
    alpha : float
        Forgetting factor of the cumulative sums, in (0, 1] (River's default 1 - 1e-4).
    mode : {"both", "up", "down"}
        Which direction of change is tested.

    Notes
    -----
    The statistic after a sample is River's test value, ``max(m_T - min m, max M - M_T)``
    for ``"both"`` (0 before ``min_instances`` samples): River compares exactly this with
    ``threshold``. It is computed by a compiled copy of River's recursion, every
    floating-point operation in River's order, so statistic and alarms are River's bit for
    bit (the tests compare them with River's own ``update`` and ``drift_detected`` on random
    streams with restarts; the first use in a process checks the installed River too). At
    ~5 ns per sample instead of River's ~1 us, a one-hour ARL0 can be calibrated by direct
    simulation, which this statistic needs: it never forgets the start of its run, so a
    tail fit does not apply (docs/benchmark.md).
    """

    threshold_param = "threshold"

    def __init__(
        self,
        threshold: float = 50.0,
        delta: float = 0.005,
        min_instances: int = 30,
        alpha: float = 1.0 - 1e-4,
        mode: str = "both",
    ) -> None:
        self.threshold = threshold
        self.delta = delta
        self.min_instances = min_instances
        self.alpha = alpha
        self.mode = mode

    def init_state(self) -> dict[str, Any]:
        river = require("river_page_hinkley")
        h = threshold(self.threshold, "threshold")
        delta = positive(self.delta, "delta", allow_zero=True)
        n_min = integer(self.min_instances, "min_instances", minimum=1)
        alpha = positive(self.alpha, "alpha")
        if alpha > 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha!r}")
        mode = _mode(self.mode, "mode", ("both", "up", "down"))
        _check_recursion_is_rivers(river.__version__)
        code = ("both", "up", "down").index(mode)
        params = np.array([delta, alpha, h, float(n_min), float(code)])
        return {"st": _ph.fresh_state(), "p": params}

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        s, alarm = _ph.page_hinkley_step(state["st"], v, state["p"])
        return float(s), bool(alarm)

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=bool)
        _ph.page_hinkley_process(
            np.ascontiguousarray(x, dtype=float), state["st"], state["p"], stat, alarm
        )
        return stat, alarm


@functools.cache
def _check_recursion_is_rivers(version: str) -> None:
    """Raise if the installed River's PageHinkley no longer runs the compiled recursion.

    Once per River version and process: a River release that changed its update would
    otherwise make ``river_page_hinkley`` silently another detector.
    """
    from river import drift

    rng = np.random.default_rng(20261223)
    x = rng.standard_normal(600) + np.repeat([0.0, 1.5, -1.5], 200)
    ph, st = drift.PageHinkley(threshold=8.0), _ph.fresh_state()
    p = np.array([0.005, 1.0 - 1e-4, 8.0, 30.0, 0.0])
    for v in x.tolist():
        ph.update(v)
        _, alarm = _ph.page_hinkley_step(st, v, p)
        if bool(alarm) != ph.drift_detected or st[2] != ph._sum_increase:
            raise RuntimeError(
                f"river {version}'s drift.PageHinkley no longer runs the Page-Hinkley "
                "recursion nhms compiles for 'river_page_hinkley'; install the river "
                "release nhms[peers] pins, or report it"
            )


class RiverADWIN(_Peer):
    """River's ``drift.ADWIN`` (registered as ``river_adwin``), thresholded on ``ln(1/delta)``.

    ADWIN alarms when two sub-windows of its adaptive window have means further apart than
    a Hoeffding/Bernstein bound at confidence ``delta``; smaller ``delta`` alarms later.
    Its threshold here is ``h = ln(1/delta)`` (what enters the bound), so that a larger
    threshold means fewer false alarms, as for every other detector.

    River exposes only the alarm, not the margin by which the bound is crossed, so the
    statistic is built from a grid of ADWINs fed the same samples, at ``h_j = j h_step``
    (``j = 1 .. h_max / h_step``): it is the largest ``h_j`` whose ADWIN has alarmed since
    the last restart (0 before any). Up to its first alarm an ADWIN's window does not depend
    on ``delta``, so a grid member alarms no later than every member above it, the statistic
    is threshold-free and the detector with threshold ``h`` alarms exactly when River's
    ADWIN at ``delta = exp(-h_j)`` does, ``h_j`` the first grid value above ``h``. An ADWIN
    that has alarmed is dropped, so the cost per sample is that of the members above the
    statistic (about 0.4 us each).

    Parameters
    ----------
    h : float
        ``ln(1/delta)``; the default is River's ``delta = 0.002``. ``inf`` never alarms.
    clock, max_buckets, min_window_length, grace_period : int
        River's ADWIN parameters (its defaults 32, 5, 5, 10): the window is tested every
        ``clock`` samples, after ``grace_period`` samples.
    h_step, h_max : float
        The grid of ``ln(1/delta)`` (a threshold at or above ``h_max`` never alarms).
    """

    threshold_param = "h"

    def __init__(
        self,
        h: float = math.log(1.0 / 0.002),
        clock: int = 32,
        max_buckets: int = 5,
        min_window_length: int = 5,
        grace_period: int = 10,
        h_step: float = 0.25,
        h_max: float = 25.0,
    ) -> None:
        self.h = h
        self.clock = clock
        self.max_buckets = max_buckets
        self.min_window_length = min_window_length
        self.grace_period = grace_period
        self.h_step = h_step
        self.h_max = h_max

    def init_state(self) -> dict[str, Any]:
        require("river_adwin")
        drift = importlib.import_module("river.drift")
        h = threshold(self.h, "h")
        step = positive(self.h_step, "h_step")
        top = positive(self.h_max, "h_max")
        ratio = top / step
        if not 1.0 <= ratio <= 10_000.0:
            raise ValueError(
                f"h_max / h_step must give 1 to 10000 grid values, got h_max = {self.h_max!r}, "
                f"h_step = {self.h_step!r}"
            )
        kw = {
            "clock": integer(self.clock, "clock", minimum=1),
            "max_buckets": integer(self.max_buckets, "max_buckets", minimum=1),
            "min_window_length": integer(self.min_window_length, "min_window_length", minimum=1),
            "grace_period": integer(self.grace_period, "grace_period", minimum=1),
        }
        grid = [step * (j + 1) for j in range(math.floor(ratio + 1e-9))]
        state: dict[str, Any] = {
            "h": h,
            "alarmed": False,
            "grid": grid,
            "kw": kw,
            "adwin": drift.ADWIN,
        }
        self._fresh(state)
        return state

    def _fresh(self, state: dict[str, Any]) -> None:
        make, kw = state["adwin"], state["kw"]
        state["alive"] = [(hj, make(delta=math.exp(-hj), **kw)) for hj in state["grid"]]
        state["stat"] = 0.0

    def _advance(self, v: float, state: dict[str, Any]) -> float:
        alive = state["alive"]
        for _, a in alive:
            a.update(v)
        fired = [hj for hj, a in alive if a.drift_detected]
        if fired:
            state["stat"] = max(state["stat"], fired[-1])
            state["alive"] = [(hj, a) for hj, a in alive if not a.drift_detected]
        return float(state["stat"])


class FOCuS(_Peer):
    """FOCuS for a change in mean of Gaussian data (``changepoint-online``'s ``Focus``,
    registered as ``focus``).

    The statistic is Focus's ``statistic()``: the log generalised likelihood ratio of a
    change of mean of unknown size at an unknown time since the last restart, for unit
    variance (the input is standardised), maximised exactly over every change time by
    functional pruning (Romano, Eckley, Fearnhead & Rigaill 2023).

    Parameters
    ----------
    threshold : float
        Alarm threshold on the log-likelihood ratio. ``inf`` never alarms.
    pre_change_mean : float or None
        The in-control mean of the (standardised) input, 0 by default; ``None`` estimates
        it too (Focus's pre-change mean unknown).
    side : {"both", "right", "left"}
        Changes tested: both directions, increases only or decreases only.
    """

    threshold_param = "threshold"

    def __init__(
        self, threshold: float = 10.0, pre_change_mean: float | None = 0.0, side: str = "both"
    ) -> None:
        self.threshold = threshold
        self.pre_change_mean = pre_change_mean
        self.side = side

    def init_state(self) -> dict[str, Any]:
        cpo = require("focus")
        h = threshold(self.threshold, "threshold")
        loc = self.pre_change_mean
        if loc is not None:
            from ._checks import finite

            loc = finite(loc, "pre_change_mean")
        side = _mode(self.side, "side", ("both", "right", "left"))
        state: dict[str, Any] = {
            "h": h,
            "alarmed": False,
            "make": lambda: cpo.Focus(cpo.Gaussian(loc=loc), side=side),
        }
        self._fresh(state)
        return state

    def _fresh(self, state: dict[str, Any]) -> None:
        state["focus"] = state["make"]()

    def _advance(self, v: float, state: dict[str, Any]) -> float:
        f = state["focus"]
        f.update(v)
        return float(f.statistic())
