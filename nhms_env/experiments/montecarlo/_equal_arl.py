"""Every detector of a benchmark calibrated to the same in-control ARL, and that ARL measured.

``BenchmarkConfig(arl0_s=A)`` (``nhms benchmark --arl0 A``): before the runs, each detector's
threshold parameter is calibrated to in-control ARL ``A`` seconds (``A / dt`` samples at the
benchmark's 1 kHz) by :func:`detectors.calibrate_arl` and the ARL0 of the calibrated detector
is measured on independent seeds by :func:`detectors.measure_arl0`. Neither is rewritten
here; they choose, per detector, the exact Markov chain (the plain CUSUM), direct simulation
(when the budget holds enough runs of several ARL0), or the generalised Pareto tail fit of
threshold-free block maxima (operational rates such as one hour at 1 kHz).

The detector calibrated is the one the benchmark runs, as the benchmark configures it: under
the in-control model of the calibration (the detector's input white and Gaussian with the run's
in-control mean and standard deviation) a detector given ``mu0``/``sigma`` (``in_control
"params"``) sees what ``mu0 = 0, sigma = 1`` sees on white standard normal noise, a
standardised one (``"standardise"``) sees white standard normal noise, and a ``"raw"`` one (the
GLRTs, location- and scale-invariant) is fed white standard normal noise too. A detector that
runs on another detector's statistic (``DetectorSpec.input``, e.g. the adaptive GLRT on the
windowed GLRT) is calibrated on that statistic of white noise: :class:`StatisticNoise` is the
input stream the calibration feeds it.

Seeds: the calibrations use ``SeedSequence(seed, spawn_key=(EQUAL_ARL_KEY, 0))`` and the
measurements ``(EQUAL_ARL_KEY, 1)``, the same for every detector (common random numbers:
every detector is calibrated on the same white noise), independent of the scenarios' seeds,
of the detector order, of chunking and of the back-end.
"""

from __future__ import annotations

import asyncio
import copy
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..._threads import NumbaThreads
from ..scenarios import PAPER
from ._config import BenchmarkConfig
from ._resolve import Resolved, resolve_all
from ._specs import DetectorSpec

__all__ = [
    "EQUAL_ARL_KEY",
    "DetectorCalibration",
    "StatisticNoise",
    "calibrate_detectors",
    "calibration_target",
    "with_calibrated_grids",
]

#: First spawn-key entry of the calibration seeds (apart from every scenario's and the model's).
EQUAL_ARL_KEY = 0x4551414C


@dataclass(frozen=True)
class DetectorCalibration:
    """One detector of the benchmark calibrated to the common ARL0.

    Attributes
    ----------
    name : str
        The detector's name in the benchmark.
    calibration : detectors.ARLCalibration
        The calibrated threshold (``threshold``, ``threshold_param``), how it was found
        (``method``) and its accuracy, in samples.
    measured : detectors.ARLEstimate
        The ARL0 the calibrated detector has, measured on seeds independent of the
        calibration's, with its interval, in samples (``method`` says how: ``"markov-chain"``,
        ``"geometric"`` or ``"exponential-censored"`` for direct simulation, ``"tail-fit"``).
    """

    name: str
    calibration: Any
    measured: Any

    @property
    def threshold(self) -> float:
        """The calibrated value of the detector's threshold parameter."""
        return float(self.calibration.threshold)


class StatisticNoise:
    """In-control input of a detector that runs on another detector's statistic.

    Draws white standard normal samples exactly as the calibration's own white noise does
    (``rng.standard_normal(n)``; so the same seeds give the same underlying noise), runs
    them through ``source`` (the feeding detector, at the threshold its spec's statistic is
    read at) and applies ``transform`` to the feeding statistic of the whole run so far: the
    last ``n`` values are exactly what the benchmark, which transforms a run's whole
    statistic at once, computes for those samples, for any causal transform. ``upstream``
    is the noise that feeds ``source`` itself (None: white noise).
    """

    def __init__(
        self,
        source: Any,
        transform: Callable[[np.ndarray], Any] | None = None,
        upstream: Any = None,
    ) -> None:
        self.source = source
        self.transform = transform
        self.upstream = upstream

    def start(self, rng: np.random.Generator) -> Any:
        """A fresh feeding detector, its input's state and an empty history."""
        det = copy.deepcopy(self.source)
        det.reset()
        inner = None if self.upstream is None else self.upstream.start(rng)
        return det, inner, []

    def sample(self, rng: np.random.Generator, n: int, state: Any) -> tuple[np.ndarray, Any]:
        """The next ``n`` samples of the (transformed) feeding statistic."""
        det, inner, history = state
        if self.upstream is None:
            x = rng.standard_normal(n)
        else:
            x, inner = self.upstream.sample(rng, n, inner)
        stat = np.asarray(det.run(np.ascontiguousarray(x, dtype=float)).statistic, dtype=float)
        if self.transform is None:
            return stat, (det, inner, history)
        history.append(stat)
        whole = np.asarray(self.transform(np.concatenate(history)), dtype=float)
        return whole[-n:].copy(), (det, inner, history)

    def __repr__(self) -> str:
        return f"StatisticNoise({self.source!r}, {self.transform!r}, {self.upstream!r})"


def _statistic_source(spec: DetectorSpec, resolved: dict[Any, Resolved]) -> tuple[Any, Any]:
    """The detector whose statistic the benchmark reads for ``spec``, and its input noise."""
    r = resolved[spec.identity()]
    # as RunStreams.statistic: at the nominal threshold if the statistic is threshold-free,
    # else at inf (threshold_crossing)
    at = spec.nominal if spec.threshold_free else float("inf")
    det = r.build(spec, at, 0.0, 1.0)
    return det, _input_noise(spec, resolved)


def _input_noise(spec: DetectorSpec, resolved: dict[Any, Resolved]) -> Any:
    if spec.input is None:
        return None
    source, upstream = _statistic_source(spec.input, resolved)
    return StatisticNoise(source, spec.transform, upstream)


def calibration_target(spec: DetectorSpec, resolved: dict[Any, Resolved]) -> tuple[Any, Any]:
    """``(detector, noise)`` to calibrate for ``spec``: the detector as the benchmark builds
    it under the in-control model (``mu0 = 0``, ``sigma = 1`` where it takes them; module
    docstring), at its nominal threshold, and the in-control input (None: white standard
    normal noise, else a :class:`StatisticNoise`)."""
    r = resolved[spec.identity()]
    return r.build(spec, spec.nominal, 0.0, 1.0), _input_noise(spec, resolved)


def seeds(seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """The calibration's and the measurement's root seeds (module docstring)."""
    return (
        np.random.SeedSequence(seed, spawn_key=(EQUAL_ARL_KEY, 0)),
        np.random.SeedSequence(seed, spawn_key=(EQUAL_ARL_KEY, 1)),
    )


_Task = tuple[BenchmarkConfig, int]


def _calibrate(
    cfg: BenchmarkConfig, index: int, client: Any = None
) -> tuple[int, DetectorCalibration]:
    from detectors import measure_arl0
    from detectors.calibration import calibrate_arl

    assert cfg.arl0_s is not None
    spec = cfg.specs[index]
    det, noise = calibration_target(spec, resolve_all(cfg.specs))
    target = cfg.arl0_s / PAPER.dt
    budget = cfg.arl0_max_samples
    s_cal, s_meas = seeds(cfg.seed)
    try:
        cal = calibrate_arl(det, target, seed=s_cal, max_samples=budget, client=client, noise=noise)
        # A statistic the calibration read directly (bounded, such as Eq. (41)'s clipped g,
        # where no tail fit applies) is measured directly too.
        how = "direct" if cal.method == "direct" else "auto"
        est = measure_arl0(
            cal.apply(det), seed=s_meas, method=how, max_samples=budget, client=client, noise=noise
        )
    except ValueError as exc:
        raise ValueError(
            f"arl0_s = {cfg.arl0_s:g} (--arl0): detector {spec.name!r} cannot be calibrated to an "
            f"in-control ARL of {cfg.arl0_s:g} s ({target:.6g} samples): {exc}"
        ) from None
    return index, DetectorCalibration(spec.name, cal, est)


def calibrate_task(task: _Task) -> tuple[int, DetectorCalibration]:
    """Calibrate and measure detector number ``index`` of ``config``: ``(config, index)``
    (a module-level function, so local processes and Dask can run it)."""
    cfg, index = task
    with NumbaThreads(1):
        return _calibrate(cfg, index)


def calibrate_detectors(
    config: BenchmarkConfig,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    scheduler_timeout: float = 10.0,
    progress: bool = False,
) -> tuple[DetectorCalibration, ...]:
    """Calibrate every detector of ``config`` to ``config.arl0_s`` and measure its ARL0.

    Locally the detectors are spread over ``workers`` processes (one task each, in this
    process when ``workers == 1``); with ``scheduler`` (a Dask address) each detector's
    simulated runs are spread over the cluster (``client=`` of :func:`detectors.calibrate_arl`
    and :func:`detectors.measure_arl0`). The results are the same everywhere.

    Raises
    ------
    ValueError
        If ``config.arl0_s`` is None, or a detector cannot be calibrated (the message names
        it and says why: e.g. the ARL0 is within its warm-up, its statistic is bounded below
        the threshold needed, or a detector without ``threshold_crossing`` would need more
        than the budget).
    """
    from tqdm.auto import tqdm

    if config.arl0_s is None:
        raise ValueError("config.arl0_s is None: give the in-control ARL to calibrate to")
    n = len(config.specs)
    bar = tqdm(total=n, desc="calibration", unit="detector", disable=not progress)
    try:
        if scheduler is not None:
            out = _on_cluster(config, scheduler, scheduler_timeout, bar)
        else:
            from ._backends import execute

            out = execute(
                calibrate_task,
                [(config, i) for i in range(n)],
                workers=min(workers, n),
                progress=lambda r: bar.update(1),
            )
    finally:
        bar.close()
    return tuple(c for _, c in sorted(out, key=lambda r: r[0]))


def _on_cluster(cfg: BenchmarkConfig, scheduler: str, timeout: float, bar: Any) -> list[Any]:
    from ._backends import lost_cluster
    from ._scheduler import connect_client

    client = connect_client(scheduler, timeout)
    try:
        out: list[Any] = []
        for i in range(len(cfg.specs)):
            try:
                out.append(_calibrate(cfg, i, client))
            except (Exception, asyncio.CancelledError) as exc:
                # the scheduler or its workers gone mid-calibration: ExecutionLost, which the
                # benchmark reports in one line (a lost future is a CancelledError)
                lost = None if isinstance(exc, ValueError) else lost_cluster(client, exc, out)
                if lost is None:
                    raise
                raise lost from None
            bar.update(1)
        return out
    finally:
        try:
            client.close(timeout=timeout)
        except Exception:  # a client whose scheduler died may fail to close; it is closed
            pass


def with_calibrated_grids(
    config: BenchmarkConfig, calibrations: tuple[DetectorCalibration, ...]
) -> BenchmarkConfig:
    """``config`` with every detector's calibrated threshold added to its grid.

    The runs then give the first alarms at the calibrated thresholds as they give every
    grid threshold's: from the one threshold-free pass of a ``threshold_crossing``
    detector, from a run at that threshold otherwise.
    """
    by_name = {c.name: c.threshold for c in calibrations}
    specs = tuple(replace(s, grid=(*s.grid, by_name[s.name])) for s in config.specs)
    return replace(config, detectors=specs)
