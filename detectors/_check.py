"""Conformance check of the detector protocol (private; exported as check_detector)."""

from __future__ import annotations

import copy
import itertools
import numbers
from typing import Any

import numpy as np

__all__ = ["DetectorCheckError", "check_detector"]


class DetectorCheckError(AssertionError):
    """A detector does not follow the protocol of :mod:`detectors.base`."""


def _fail(name: str, what: str) -> None:
    raise DetectorCheckError(f"{name}: {what}")


def _same(a: Any, b: Any) -> bool:
    a = np.asarray(a)
    b = np.asarray(b)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))


def _check_signal(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    x[n // 3 :] += 2.0
    x[2 * n // 3 :] *= 3.0
    y = rng.standard_normal(n) * 0.5
    y[n // 2 :] -= 2.5
    return x, y


def check_detector(detector: Any, *, n_samples: int = 1500, seed: int = 0) -> None:
    """Run a detector through the protocol's conformance checks.

    Works on deep copies, so ``detector`` itself is not changed. Checked:
    the protocol members exist; ``run`` returns float statistics and bool
    alarms shaped like the input and ``alarms`` are the rising edges; ``run``
    equals ``update`` sample by sample (statistic, alarm and ``.alarm``);
    chunked ``run`` equals one ``run``; ``reset`` restores the initial
    behaviour; identical copies give identical results; a 2-D batch equals
    its rows run separately; NaN/inf samples, empty and 3-D arrays raise
    ValueError and leave the state unchanged.

    Parameters
    ----------
    detector : object
        Any object with ``update``, ``alarm``, ``reset`` and ``run``.
    n_samples : int
        Length of the test signal (a mean shift at 1/3 and a variance
        increase at 2/3 of it, so that typical detectors alarm).
    seed : int
        Seed of the test signal.

    Raises
    ------
    DetectorCheckError
        (an AssertionError) naming the first check that failed.
    """
    name = type(detector).__name__
    for attr in ("update", "reset", "run"):
        if not callable(getattr(detector, attr, None)):
            _fail(name, f"has no callable {attr}()")
    x, y = _check_signal(n_samples, seed)

    def fresh() -> Any:
        d = copy.deepcopy(detector)
        d.reset()
        return d

    d = fresh()
    if d.alarm is not False and d.alarm is not np.False_:
        _fail(name, f".alarm after reset() must be False, got {d.alarm!r}")
    r = d.run(x)
    stat = np.asarray(r.statistic)
    alarm = np.asarray(r.alarm)
    if stat.shape != x.shape or stat.dtype.kind != "f":
        _fail(
            name,
            f"run(x).statistic must be a float array shaped {x.shape}, got "
            f"{stat.dtype} {stat.shape}",
        )
    if alarm.shape != x.shape or alarm.dtype != bool:
        _fail(
            name,
            f"run(x).alarm must be a bool array shaped {x.shape}, got {alarm.dtype} {alarm.shape}",
        )
    if getattr(detector, "restarts", False):
        events = np.flatnonzero(alarm)
        rule = "every alarm sample (the detector restarts after each alarm)"
    else:
        events = np.flatnonzero(alarm & ~np.concatenate(([False], alarm[:-1])))
        rule = "the indices where alarm switches False -> True"
    if not _same(np.asarray(r.alarms), events):
        _fail(name, f"run(x).alarms must be {rule}")
    if bool(d.alarm) != bool(alarm[-1]):
        _fail(name, ".alarm after run(x) must equal the last sample's alarm")

    d = fresh()
    s_upd = np.empty(n_samples)
    a_upd = np.empty(n_samples, dtype=bool)
    for i, v in enumerate(x):
        out = d.update(float(v))
        if not isinstance(out, numbers.Real):
            _fail(name, f"update(x) must return a real number, got {type(out).__name__}")
        s_upd[i] = out
        a_upd[i] = bool(d.alarm)
    if not _same(s_upd, stat):
        i = int(np.flatnonzero(~np.isclose(s_upd, stat, rtol=0, atol=0, equal_nan=True))[0])
        _fail(
            name,
            f"update() sample by sample differs from run() at sample {i}: "
            f"{s_upd[i]!r} != {stat[i]!r}",
        )
    if not _same(a_upd, alarm):
        _fail(name, "the .alarm sequence from update() differs from run().alarm")

    d = fresh()
    cuts = [0, 1, n_samples // 7, n_samples // 2, n_samples - 3, n_samples]
    parts = [d.run(x[a:b]) for a, b in itertools.pairwise(cuts) if b > a]
    if not _same(np.concatenate([p.statistic for p in parts]), stat) or not _same(
        np.concatenate([p.alarm for p in parts]), alarm
    ):
        _fail(name, "run() in chunks differs from one run() of the whole stream")

    d.run(y)
    d.reset()
    if bool(d.alarm):
        _fail(name, ".alarm must be False after reset()")
    r2 = d.run(x)
    if not _same(r2.statistic, stat) or not _same(r2.alarm, alarm):
        _fail(name, "reset() does not restore the initial behaviour (run after reset differs)")

    if not _same(fresh().run(x).statistic, stat):
        _fail(name, "two identical copies give different statistics (not deterministic)")

    d = fresh()
    rb = d.run(np.stack([x, y]))
    if np.asarray(rb.statistic).shape != (2, n_samples):
        _fail(name, "run() of a 2-D (runs, samples) array must return statistics of that shape")
    if not (_same(rb.statistic[0], stat) and _same(rb.statistic[1], fresh().run(y).statistic)):
        _fail(name, "rows of a 2-D run() differ from running each row alone")
    if not _same(rb.alarm[0], alarm):
        _fail(name, "alarms of a 2-D run() differ from running each row alone")

    d = fresh()
    k = n_samples // 2
    d.run(x[:k])
    bad_inputs: list[tuple[str, Any]] = [
        ("update(nan)", lambda: d.update(float("nan"))),
        ("update(inf)", lambda: d.update(float("inf"))),
        ("run(array with NaN)", lambda: d.run(np.concatenate([x[k : k + 5], [np.nan]]))),
        ("run(array with inf)", lambda: d.run(np.array([0.0, -np.inf]))),
        ("run(empty array)", lambda: d.run(np.array([]))),
        ("run(3-D array)", lambda: d.run(np.zeros((2, 2, 2)))),
    ]
    for label, call in bad_inputs:
        try:
            call()
        except ValueError:
            continue
        except Exception as exc:
            _fail(name, f"{label} must raise ValueError, raised {type(exc).__name__}: {exc}")
        _fail(name, f"{label} must raise ValueError, it returned normally")
    rest = d.run(x[k:])
    if not _same(rest.statistic, stat[k:]):
        _fail(name, "a rejected bad input changed the detector's state")
