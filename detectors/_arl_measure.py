"""The in-control ARL a configured detector actually has: :func:`measure_arl0`, and the
threshold bookkeeping it shares with :mod:`detectors.calibration` (which calibrates a threshold
to a target ARL0; see its docstring for the methods)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import _arl_sim as sim
from . import _arl_tail as tail
from ._checks import _real, confidence_level, integer, positive
from ._random import seed_sequence
from .arl import ARLEstimate, arl_interval, cusum_arl

__all__ = ["DEFAULT_MAX_SAMPLES", "measure_arl0", "threshold_name"]

#: Simulated samples a calibration or a measurement may use by default.
DEFAULT_MAX_SAMPLES = 15_000_000
_MEASURE_METHODS = ("auto", "markov-chain", "direct", "tail-fit", "alarms")


def threshold_name(detector: Any) -> str:
    if isinstance(detector, type):
        raise ValueError(
            f"detector must be a configured detector instance, got the class {detector.__name__}"
        )
    name = getattr(detector, "threshold_param", None)
    if not isinstance(name, str) or not name:
        raise ValueError(
            f"detector {type(detector).__name__} declares no threshold_param (the name of its "
            "threshold parameter), so it cannot be calibrated"
        )
    for hook in ("run", "reset"):
        if not callable(getattr(detector, hook, None)):
            raise ValueError(f"detector {type(detector).__name__} has no {hook}() method")
    return name


def current_threshold(detector: Any, name: str) -> float:
    value = getattr(detector, name, None)
    if value is None:
        return math.inf
    v = _real(value, f"{type(detector).__name__}.{name}", "a number")
    return v


def round_length(n: float) -> int:
    return int(math.ceil(n / sim.BASE) * sim.BASE)


def is_plain_cusum(detector: Any) -> bool:
    from .cusum import CUSUM

    return type(detector) is CUSUM


def cusum_arl_of(detector: Any, h: float) -> float:
    p = detector.get_params()
    sigma = positive(p["sigma"], "sigma")
    return cusum_arl(
        p["k"], h, -float(p["mu0"]) / sigma, two_sided=bool(p["two_sided"]), scale=1.0 / sigma
    )


def measure_arl0(
    detector: Any,
    *,
    seed: Any = None,
    method: str = "auto",
    n_runs: int | None = None,
    run_length: int | None = None,
    max_samples: float = DEFAULT_MAX_SAMPLES,
    confidence: float = 0.95,
    client: Any = None,
    noise: Any = None,
) -> ARLEstimate:
    """The in-control ARL [samples] a configured detector actually has, with an interval.

    Run lengths as in :func:`threshold_for_arl`. The plain CUSUM is computed by its Markov
    chain; other detectors are simulated (``n_runs`` runs, default 400, sharing
    ``max_samples``): a ``threshold_crossing`` detector is read from its threshold-free
    statistic directly when at least 30 runs alarm (``method="direct"`` forces it), else
    from the tail fit (``"tail-fit"``); other detectors, or any with ``method="alarms"``,
    are run as configured and their own first alarms read (a censored exponential
    interval), which checks the ``threshold_crossing`` promise itself. Use a seed
    independent of the calibration's to check a calibrated threshold.

    Returns
    -------
    ARLEstimate
        ``.seconds(fs)`` converts to seconds for a sampling rate ``fs``.
    """
    name = threshold_name(detector)
    if method not in _MEASURE_METHODS:
        raise ValueError(f"method must be one of {_MEASURE_METHODS}, got {method!r}")
    conf = confidence_level(confidence)
    budget = positive(max_samples, "max_samples")
    h = current_threshold(detector, name)
    if method in ("auto", "markov-chain") and noise is None and is_plain_cusum(detector):
        a = cusum_arl_of(detector, h)
        return ARLEstimate(a, a, a, conf, 0, 0, "markov-chain")
    if method == "markov-chain":
        raise ValueError("method='markov-chain' applies to CUSUM under white noise only")
    if math.isinf(h):
        return ARLEstimate(math.inf, math.inf, math.inf, conf, 0, 0, "never-alarms")
    runs_n = 400 if n_runs is None else integer(n_runs, "n_runs", minimum=2)
    if run_length is None:
        length = int(budget // runs_n) // sim.BASE * sim.BASE
    else:
        length = round_length(integer(run_length, "run_length", minimum=sim.BASE))
    if runs_n * length > budget:
        raise ValueError(f"{runs_n} runs of {length} samples exceed max_samples = {budget:.3g}")
    white = sim.WhiteNoise() if noise is None else noise
    root = seed_sequence(seed)
    if method == "alarms" or not getattr(detector, "threshold_crossing", False):
        rl = np.array(
            sim.simulate(detector, root, runs_n, length, white, free=False, client=client)
        )
        cens = rl < 0
        return arl_interval(np.where(cens, length, rl), conf, censored=cens)
    runs = sim.simulate(
        sim.never_alarming(detector, name), root, runs_n, length, white, client=client
    )
    direct = tail.direct_estimate(runs, h, conf)
    if method == "direct" or (method == "auto" and direct.n_alarms >= 30):
        return direct
    fit = tail.fit_tail(runs)
    if h <= fit.u:  # below the fitted tail: the runs answer directly
        return direct
    return fit.estimate(h, conf)


#: runs of a direct calibration, the fewest that still make one, and runs of a tail fit
_DIRECT_RUNS = 1000
_MIN_DIRECT_RUNS = 200
_TAIL_RUNS = 200


def check_arl0(arl0: Any) -> float:
    """``arl0`` as a float, or a ValueError naming it."""
    a = _real(arl0, "arl0", "a number of samples > 1")
    if not (a > 1.0 and math.isfinite(a)):
        raise ValueError(f"arl0 must be a finite number of samples > 1, got {arl0!r}")
    return a


def simulation_design(
    arl0: float, method: str, n_runs: Any, run_length: Any, budget: float
) -> tuple[str, int, int]:
    """(method, runs, run length) of a simulated calibration within ``budget`` samples."""
    if run_length is not None:
        length = round_length(integer(run_length, "run_length", minimum=sim.BASE))
    else:
        length = 0
    runs = None if n_runs is None else integer(n_runs, "n_runs", minimum=10)
    direct_length = length or round_length(4.0 * arl0)
    if method in ("auto", "direct"):
        r = runs if runs is not None else min(_DIRECT_RUNS, int(budget // direct_length))
        if method == "direct" or r >= _MIN_DIRECT_RUNS:
            return "direct", max(r, 1), direct_length
    r = runs if runs is not None else _TAIL_RUNS
    return "tail-fit", r, length or int(budget // r) // sim.BASE * sim.BASE
