"""Conformance checks of the streaming protocol: update, alarm, reset, run (private).

Each check takes a deep copy of the detector and a :class:`CheckData` and fails through
:func:`fail`; :mod:`detectors._check` names and runs them.
"""

from __future__ import annotations

import copy
import itertools
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

from ._check_support import CheckData, DetectorCheckError, fail, first_difference, fresh, same

__all__ = ["CheckData", "DetectorCheckError", "stream_checks"]


def check_protocol_members(detector: Any, data: CheckData) -> None:
    """update, reset and run are callable and alarm is readable."""
    for attr in ("update", "reset", "run"):
        if not callable(getattr(detector, attr, None)):
            fail(f"has no callable {attr}()")
    try:
        detector.alarm  # noqa: B018  (reading it is the check)
    except AttributeError:
        fail("has no alarm attribute")


def check_alarm_false_after_reset(detector: Any, data: CheckData) -> None:
    """.alarm is False after reset(), also after alarms."""
    d = fresh(detector)
    if d.alarm is not False and d.alarm is not np.False_:
        fail(f".alarm after reset() must be False, got {d.alarm!r}")
    d.run(data.strong)
    d.reset()
    if bool(d.alarm):
        fail(".alarm must be False after reset()")


def check_run_output(detector: Any, data: CheckData) -> None:
    """run(x) returns float statistics and bool alarms shaped like x."""
    x = data.x
    r = fresh(detector).run(x)
    stat = np.asarray(r.statistic)
    alarm = np.asarray(r.alarm)
    if stat.shape != x.shape or stat.dtype.kind != "f":
        fail(
            f"run(x).statistic must be a float array shaped {x.shape}, got "
            f"{stat.dtype} {stat.shape}"
        )
    if alarm.shape != x.shape or alarm.dtype != bool:
        fail(f"run(x).alarm must be a bool array shaped {x.shape}, got {alarm.dtype} {alarm.shape}")


def check_alarm_events(detector: Any, data: CheckData) -> None:
    """run(x).alarms are the alarm events its restarts flag defines."""
    for x in (data.x, data.strong):
        r = fresh(detector).run(x)
        alarm = np.asarray(r.alarm)
        if getattr(detector, "restarts", False):
            events = np.flatnonzero(alarm)
            rule = "every alarm sample (the detector restarts after each alarm)"
        else:
            events = np.flatnonzero(alarm & ~np.concatenate(([False], alarm[:-1])))
            rule = "the indices where alarm switches False -> True"
        if not same(np.asarray(r.alarms), events):
            fail(f"run(x).alarms must be {rule}")


def check_alarm_after_run(detector: Any, data: CheckData) -> None:
    """.alarm after run(x) equals the last sample's alarm."""
    for x in (data.x, data.strong, data.strong[: data.n // 2]):
        d = fresh(detector)
        r = d.run(x)
        if bool(d.alarm) != bool(np.asarray(r.alarm)[-1]):
            fail(".alarm after run(x) must equal the last sample's alarm")


def check_update_equals_run(detector: Any, data: CheckData) -> None:
    """update() sample by sample equals run(): statistic, alarm and .alarm, bit for bit."""
    x = data.x
    r = fresh(detector).run(x)
    stat = np.asarray(r.statistic)
    d = fresh(detector)
    s_upd = np.empty(x.size)
    a_upd = np.empty(x.size, dtype=bool)
    for i, v in enumerate(x):
        out = d.update(float(v))
        if not isinstance(out, numbers.Real):
            fail(f"update(x) must return a real number, got {type(out).__name__}")
        s_upd[i] = out
        a_upd[i] = bool(d.alarm)
    if not same(s_upd, stat):
        i = first_difference(s_upd, stat)
        fail(
            f"update() sample by sample differs from run() at sample {i}: "
            f"{s_upd[i]!r} != {stat[i]!r}"
        )
    if not same(a_upd, r.alarm):
        fail("the .alarm sequence from update() differs from run().alarm")


def check_chunked_run_equals_run(detector: Any, data: CheckData) -> None:
    """run() in uneven chunks equals one run() of the whole stream, bit for bit."""
    x = data.x
    n = x.size
    r = fresh(detector).run(x)
    d = fresh(detector)
    cuts = [0, 1, n // 7, n // 2, n - 3, n]
    parts = [d.run(x[a:b]) for a, b in itertools.pairwise(cuts) if b > a]
    if not same(np.concatenate([p.statistic for p in parts]), r.statistic) or not same(
        np.concatenate([p.alarm for p in parts]), r.alarm
    ):
        fail("run() in chunks differs from one run() of the whole stream")


def check_reset_restores_initial_behaviour(detector: Any, data: CheckData) -> None:
    """After run(y) and reset(), run(x) equals a fresh detector's run(x)."""
    r = fresh(detector).run(data.x)
    d = fresh(detector)
    d.run(data.y)
    d.reset()
    r2 = d.run(data.x)
    if not same(r2.statistic, r.statistic) or not same(r2.alarm, r.alarm):
        fail("reset() does not restore the initial behaviour (run after reset differs)")


def check_deterministic(detector: Any, data: CheckData) -> None:
    """Two identical copies give identical statistics."""
    if not same(fresh(detector).run(data.x).statistic, fresh(detector).run(data.x).statistic):
        fail("two identical copies give different statistics (not deterministic)")


def check_batch_rows_are_independent_runs(detector: Any, data: CheckData) -> None:
    """Each row of a 2-D run() equals running that row alone; the state is unchanged."""
    x, y = data.x, data.y
    d = fresh(detector)
    d.run(y[: data.n // 3])
    rb = copy.deepcopy(d).run(np.stack([x, y]))
    if np.asarray(rb.statistic).shape != (2, data.n):
        fail("run() of a 2-D (runs, samples) array must return statistics of that shape")
    for i, row in enumerate((x, y)):
        alone = copy.deepcopy(d).run(row)
        if not (same(rb.statistic[i], alone.statistic) and same(rb.alarm[i], alone.alarm)):
            fail("rows of a 2-D run() differ from running each row alone")
    after_batch = copy.deepcopy(d)
    after_batch.run(np.stack([x, y]))
    if not same(after_batch.run(x).statistic, copy.deepcopy(d).run(x).statistic):
        fail("a 2-D run() changed the detector's own state (rows must start from a copy)")


def _bad_inputs(d: Any, data: CheckData) -> list[tuple[str, Callable[[], Any]]]:
    k = data.n // 2
    x = data.x
    return [
        ("update(nan)", lambda: d.update(float("nan"))),
        ("update(inf)", lambda: d.update(float("inf"))),
        ("run(array with NaN)", lambda: d.run(np.concatenate([x[k : k + 5], [np.nan]]))),
        ("run(array with inf)", lambda: d.run(np.array([0.0, -np.inf]))),
        ("run(empty array)", lambda: d.run(np.array([]))),
        ("run(3-D array)", lambda: d.run(np.zeros((2, 2, 2)))),
    ]


def check_rejects_bad_input(detector: Any, data: CheckData) -> None:
    """NaN/inf samples, empty and 3-D arrays raise ValueError."""
    d = fresh(detector)
    d.run(data.x[: data.n // 2])
    for label, call in _bad_inputs(d, data):
        try:
            call()
        except ValueError:
            continue
        except Exception as exc:
            fail(f"{label} must raise ValueError, raised {type(exc).__name__}: {exc}")
        fail(f"{label} must raise ValueError, it returned normally")


def check_rejected_input_leaves_state(detector: Any, data: CheckData) -> None:
    """A rejected input leaves the detector's state unchanged."""
    k = data.n // 2
    ref = fresh(detector).run(data.x).statistic
    d = fresh(detector)
    d.run(data.x[:k])
    for _label, call in _bad_inputs(d, data):
        try:
            call()
        except ValueError:
            pass
    rest = d.run(data.x[k:])
    if not same(rest.statistic, np.asarray(ref)[k:]):
        fail("a rejected bad input changed the detector's state")


def stream_checks(detector: Any) -> list[Callable[[Any, CheckData], None]]:
    """The stream checks, protocol members first (every detector gets all of them)."""
    return [
        check_protocol_members,
        check_alarm_false_after_reset,
        check_run_output,
        check_alarm_events,
        check_alarm_after_run,
        check_update_equals_run,
        check_chunked_run_equals_run,
        check_reset_restores_initial_behaviour,
        check_deterministic,
        check_batch_rows_are_independent_runs,
        check_rejects_bad_input,
        check_rejected_input_leaves_state,
    ]
