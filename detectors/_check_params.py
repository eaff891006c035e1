"""Conformance checks of parameters, the threshold contract and restarts (private).

scikit-learn's estimator rules for parameters (a constructor only stores its arguments;
``get_params``/``set_params``/``clone`` round-trip), and the class attributes
``threshold_param``, ``threshold_crossing`` and ``restarts`` that calibration and the
benchmarks rely on (see :class:`detectors.Detector`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ._check_support import CheckData, fail, fresh, params_equal, same

__all__ = ["parameter_checks"]


class _Sentinel:
    """A parameter value no detector accepts: shows whether a constructor validates."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"<sentinel for {self.name}>"


def _has_params(detector: Any) -> bool:
    return callable(getattr(detector, "get_params", None)) and callable(
        getattr(detector, "set_params", None)
    )


def check_init_only_stores_parameters(detector: Any, data: CheckData) -> None:
    """The constructor only stores its arguments, unchanged (no validation, no computation)."""
    cls = type(detector)
    params = detector.get_params()
    public = {k for k in vars(cls(**params)) if not k.startswith("_")}
    extra = sorted(public - set(params))
    if extra:
        fail(f"the constructor sets attributes that are not parameters: {extra}")
    sentinels = {name: _Sentinel(name) for name in params}
    try:
        obj = cls(**sentinels)
        obj.set_params(**sentinels)
    except Exception as exc:
        fail(
            "the constructor and set_params must only store their arguments (validate "
            f"them in init_state, at reset() or the first sample); with values no detector "
            f"accepts they raised {type(exc).__name__}: {exc}"
        )
    got = obj.get_params()
    changed = sorted(k for k in sentinels if got.get(k) is not sentinels[k])
    if changed:
        fail(f"parameter(s) {changed} are not stored unchanged under their own names")


def check_get_set_params_round_trip(detector: Any, data: CheckData) -> None:
    """set_params(**get_params()) returns self, changes nothing and drops the state."""
    params = detector.get_params()
    d = fresh(detector)
    d.run(data.strong)
    if d.set_params(**copy.deepcopy(params)) is not d:
        fail("set_params must return the detector itself")
    if not params_equal(d.get_params(), params):
        fail("get_params after set_params(**get_params()) differs from get_params before")
    if bool(d.alarm):
        fail("set_params must drop the streaming state (.alarm stayed on)")
    if not same(d.run(data.x).statistic, fresh(detector).run(data.x).statistic):
        fail("set_params must drop the streaming state (the next run continued the old one)")
    try:
        d.set_params(no_such_parameter_xyz=1)
    except ValueError:
        return
    except Exception as exc:
        fail(f"set_params(unknown name) must raise ValueError, raised {type(exc).__name__}")
    fail("set_params(unknown name) must raise ValueError, it returned normally")


def check_clone(detector: Any, data: CheckData) -> None:
    """clone() is a new detector of the same type and parameters, without state."""
    d = fresh(detector)
    d.run(data.strong[: data.n // 2])
    c = d.clone()
    if c is d or type(c) is not type(d):
        fail(f"clone() must return a new {type(d).__name__}, got {c!r}")
    if not params_equal(c.get_params(), d.get_params()):
        fail("clone() has different parameters")
    if bool(c.alarm) or not same(c.run(data.x).statistic, fresh(detector).run(data.x).statistic):
        fail("clone() must start from a fresh state, not continue the original's stream")


def _threshold_param(detector: Any) -> str:
    name = getattr(detector, "threshold_param", None)
    if not isinstance(name, str):
        fail(f"threshold_param must be a parameter name (str) or None, got {name!r}")
    return str(name)


def _with_threshold(detector: Any, value: float) -> Any:
    name = _threshold_param(detector)
    if callable(getattr(detector, "clone", None)):
        return detector.clone(**{name: value})
    d = copy.deepcopy(detector)
    d.set_params(**{name: value})
    return d


def check_threshold_param_is_a_parameter(detector: Any, data: CheckData) -> None:
    """threshold_param names a constructor parameter (get_params has it)."""
    name = _threshold_param(detector)
    if not _has_params(detector):
        fail("a detector declaring threshold_param needs get_params() and set_params()")
    if name not in detector.get_params():
        fail(
            f"threshold_param {name!r} is not a constructor parameter; the parameters are "
            f"{sorted(detector.get_params())}"
        )


def check_threshold_inf_never_alarms(detector: Any, data: CheckData) -> None:
    """The threshold at inf never alarms, even on a large change."""
    d = _with_threshold(detector, math.inf)
    for x in (data.x, data.y, data.strong):
        if np.asarray(fresh(d).run(x).alarm).any():
            fail(f"{_threshold_param(detector)}=inf must never alarm, but run(x) alarmed")


def _crossing_levels(stat: np.ndarray) -> list[float]:
    pos = stat[np.isfinite(stat) & (stat > 0)]
    if pos.size == 0:
        return [1.0]
    levels = [*np.quantile(pos, [0.25, 0.5, 0.9, 0.99]).tolist(), float(pos.max()) * 2.0]
    return sorted({float(v) for v in levels if v > 0})


def _first(mask: np.ndarray) -> int:
    hit = np.flatnonzero(mask)
    return int(hit[0]) if hit.size else -1


def check_threshold_crossing(detector: Any, data: CheckData) -> None:
    """threshold_crossing holds: the first alarm at c is the first crossing of c at inf."""
    name = _threshold_param(detector)
    for x in (data.x, data.strong):
        ref = np.asarray(fresh(_with_threshold(detector, math.inf)).run(x).statistic)
        tried = 0
        for c in _crossing_levels(ref):
            try:
                r = fresh(_with_threshold(detector, c)).run(x)
            except ValueError:
                continue  # a level the detector's other parameters do not allow
            tried += 1
            first = _first(np.asarray(r.alarm))
            expected = _first(ref > c)
            if first != expected:
                fail(
                    f"with {name}={c:.6g} the first alarm is at sample {first}, but the "
                    f"statistic at {name}=inf first exceeds it at {expected}"
                )
            upto = x.size if first < 0 else first + 1
            if not same(np.asarray(r.statistic)[:upto], ref[:upto]):
                fail(f"the statistic up to the first alarm depends on {name} ({name}={c:.6g})")
        if tried == 0:
            fail(f"no level tried for {name} was accepted by the detector")


def _alarming(detector: Any, data: CheckData) -> tuple[Any, Any, np.ndarray]:
    # the detector (at a lower threshold if it does not alarm on x) and its run of x
    x = data.strong
    d = fresh(detector)
    r = d.run(x)
    tp = getattr(detector, "threshold_param", None)
    if not np.asarray(r.alarm).any() and isinstance(tp, str) and _has_params(detector):
        ref = np.asarray(fresh(_with_threshold(detector, math.inf)).run(x).statistic)
        for c in reversed(_crossing_levels(ref)[:-1]):
            try:
                d = fresh(_with_threshold(detector, c))
                r = copy.deepcopy(d).run(x)
            except ValueError:
                continue
            if np.asarray(r.alarm).any():
                break
    return d, r, x


def check_restarts_flag(detector: Any, data: CheckData) -> None:
    """The restarts flag agrees with .alarms and, if True, the statistic restarts."""
    restarts = bool(getattr(detector, "restarts", False))
    d, r, x = _alarming(detector, data)
    if hasattr(r, "restarts") and bool(r.restarts) != restarts:
        fail(f"run(x).restarts is {r.restarts!r} but the detector's restarts is {restarts}")
    if not restarts:
        return
    stat = np.asarray(r.statistic)
    for i in np.flatnonzero(np.asarray(r.alarm))[:3]:
        if i + 1 >= x.size:
            continue
        after = fresh(d).run(x[i + 1 :]).statistic
        if not same(stat[i + 1 :], after):
            fail(
                f"restarts is True, but after the alarm at sample {i} the statistic differs "
                "from a fresh detector's on the following samples"
            )


def parameter_checks(detector: Any) -> list[Callable[[Any, CheckData], None]]:
    """The parameter, threshold and restart checks that apply to ``detector``."""
    checks: list[Callable[[Any, CheckData], None]] = []
    if _has_params(detector):
        checks += [check_init_only_stores_parameters, check_get_set_params_round_trip]
        if callable(getattr(detector, "clone", None)):
            checks.append(check_clone)
    if getattr(detector, "threshold_param", None) is not None:
        checks += [check_threshold_param_is_a_parameter, check_threshold_inf_never_alarms]
        if getattr(detector, "threshold_crossing", False):
            checks.append(check_threshold_crossing)
    checks.append(check_restarts_flag)
    return checks
