"""Monte Carlo comparison of change detectors on the NHMS leakage residual.

Every run: simulate (``simulate_batch`` per chunk), compute the leakage residual, estimate the
in-control mean and standard deviation on a training segment of the same run, and run every
detector on the monitoring segment. Detectors are run without restart (threshold +inf); the
first alarm at threshold ``c`` is then the first sample where the statistic exceeds ``c``, so
one pass per run gives the whole threshold grid: ROC (P_D against P_FA), detection delay
against false-alarm rate, in-control ARL, and, at the nominal threshold, reversion times.

Seeds: run ``i`` of scenario ``j`` uses ``SeedSequence(seed, spawn_key=(j, i))``, so results do
not depend on chunking, worker count or backend (local processes or Dask).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .scenarios import BENCHMARK_SCENARIOS, PAPER, Scenario, plant_parameters

__all__ = [
    "DETECTORS",
    "BenchmarkConfig",
    "BenchmarkResult",
    "DetectorSpec",
    "run_benchmark",
    "run_chunk",
    "run_seed",
]


@dataclass(frozen=True)
class DetectorSpec:
    """A detector of the benchmark: its threshold grid, nominal threshold and reversion rule.

    ``kind`` selects how it is run (see :func:`_statistics`); ``reverts`` says whether its
    alarm is a level (fixed threshold, hysteresis) whose switching off after the fault end is
    measured.
    """

    name: str
    kind: str
    nominal: float
    grid: tuple[float, ...]
    reverts: bool = False
    params: dict[str, float] = field(default_factory=dict)


def _geom(a: float, b: float, n: int = 40) -> tuple[float, ...]:
    return tuple(float(v) for v in np.geomspace(a, b, n))


DETECTORS: tuple[DetectorSpec, ...] = (
    DetectorSpec("glrt_fixed", "glrt", PAPER.fixed_threshold, _geom(5.0, 2000.0), True),
    DetectorSpec(
        "glrt_adaptive",
        "adaptive",
        PAPER.h1,
        tuple(float(v) for v in np.linspace(1.0, 89.0, 45)),
        True,
    ),
    DetectorSpec("cusum", "cusum", 15.0, _geom(2.0, 200.0), params={"k": 0.5}),
    DetectorSpec("glr_cusum", "glr_cusum", 20.0, _geom(2.0, 500.0), params={"window": 200}),
    DetectorSpec("ewma", "ewma", 5.0, _geom(2.0, 40.0), params={"lam": 0.05}),
    DetectorSpec("variance_cusum", "variance", 15.0, _geom(2.0, 200.0), params={"ratio": 1.5}),
)
_BY_NAME = {d.name: d for d in DETECTORS}


@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run.

    Parameters
    ----------
    runs : int
        Runs per scenario.
    seed : int
        Master seed.
    scenarios : tuple of Scenario
    detectors : tuple of DetectorSpec
    valve : float
        Constant valve opening, m.
    duration : float
        Run length, s.
    train : (float, float)
        Training segment for the in-control mean and sigma, s.
    monitor_start : float
        Start of monitoring, s (the windowed GLRTs warm up for ``window`` samples after it).
    window : int
        Eq. (40) window, samples.
    chunk_size : int
        Runs per task.
    """

    runs: int = 200
    seed: int = 0
    scenarios: tuple[Scenario, ...] = BENCHMARK_SCENARIOS
    detectors: tuple[DetectorSpec, ...] = DETECTORS
    valve: float = 1.6e-3
    duration: float = PAPER.duration
    train: tuple[float, float] = (1.0, 10.0)
    monitor_start: float = 10.0
    window: int = PAPER.window
    chunk_size: int = 25

    def __post_init__(self) -> None:
        for name in ("runs", "chunk_size", "window"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not self.scenarios:
            raise ValueError("scenarios must not be empty")
        if not any(s.fault_free for s in self.scenarios):
            raise ValueError("scenarios must include a fault-free one (false alarms, P_FA, ARL)")
        if not self.detectors:
            raise ValueError("detectors must not be empty")
        if not 0.0 < self.valve <= 1e-2:
            raise ValueError(f"valve must be an opening in (0, 1e-2] m, got {self.valve}")
        a, b = self.train
        if not 0.0 <= a < b <= self.monitor_start < self.duration:
            raise ValueError(
                "need 0 <= train[0] < train[1] <= monitor_start < duration, got "
                f"train={self.train}, monitor_start={self.monitor_start}, "
                f"duration={self.duration}"
            )
        for s in self.scenarios:
            for f in s.faults:
                if f.start < self.monitor_start + self.window * PAPER.dt:
                    raise ValueError(
                        f"scenario {s.name!r}: faults must start after the monitoring warm-up "
                        f"({self.monitor_start + self.window * PAPER.dt:g} s)"
                    )

    @classmethod
    def from_names(
        cls,
        *,
        scenarios: str | Sequence[str] | None = None,
        detectors: str | Sequence[str] | None = None,
        **kw: Any,
    ) -> BenchmarkConfig:
        """Build from comma-separated (or listed) scenario and detector names."""
        sc = BENCHMARK_SCENARIOS
        if scenarios is not None:
            names = scenarios.split(",") if isinstance(scenarios, str) else list(scenarios)
            known = {s.name: s for s in BENCHMARK_SCENARIOS}
            bad = [n for n in names if n.strip() not in known]
            if bad:
                raise ValueError(f"--scenarios: unknown {bad}; known: {sorted(known)}")
            sc = tuple(known[n.strip()] for n in names)
            if not any(s.fault_free for s in sc):
                sc = (known["fault_free"], *sc)
        de = DETECTORS
        if detectors is not None:
            names = detectors.split(",") if isinstance(detectors, str) else list(detectors)
            bad = [n for n in names if n.strip() not in _BY_NAME]
            if bad:
                raise ValueError(f"--detectors: unknown {bad}; known: {sorted(_BY_NAME)}")
            de = tuple(_BY_NAME[n.strip()] for n in names)
        return cls(scenarios=sc, detectors=de, **kw)


def run_seed(seed: int, scenario: int, run: int) -> np.random.SeedSequence:
    """The seed of run ``run`` of scenario number ``scenario`` (independent of chunking)."""
    return np.random.SeedSequence(seed, spawn_key=(scenario, run))


def _glrt_pass(x: np.ndarray, h1: float, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One pass of the adaptive GLRT: Eq. (40) statistic, Eq. (41) g and the h1 alarm."""
    from detectors import AdaptiveGLRT

    det = AdaptiveGLRT(PAPER.delta, PAPER.h, PAPER.gamma0, h1, h1 / 2, window=window)
    res, glrt = det.run_with_glrt(x)
    return glrt, res.statistic, res.alarm


def _statistics(
    spec: DetectorSpec,
    x: np.ndarray,
    mu: float,
    sigma: float,
    window: int,
    cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray | None]:
    """Non-restarting statistic over the monitoring segment, and the nominal level alarm.

    The Eq. (40) statistic does not depend on h1, so both GLRT detectors share one pass
    (``cache``, keyed by h1).
    """
    from detectors import CUSUM, EWMA, GLRCUSUM, VarianceCUSUM

    p = spec.params
    if spec.kind in ("glrt", "adaptive"):
        h1 = spec.nominal if spec.kind == "adaptive" else PAPER.h1
        if not cache:
            cache[h1] = _glrt_pass(x, h1, window)
        elif h1 not in cache:
            glrt = next(iter(cache.values()))[0]
            cache[h1] = _glrt_pass(x, h1, window)
            assert np.array_equal(cache[h1][0], glrt)
        glrt, g, alarm = cache[h1]
        if spec.kind == "glrt":
            return glrt, glrt > spec.nominal
        return g, alarm
    z_det: Any
    if spec.kind == "cusum":
        z_det = CUSUM(k=p["k"], h=1e300, mu0=mu, sigma=sigma)
    elif spec.kind == "glr_cusum":
        z_det = GLRCUSUM(int(p["window"]), h=1e300, mu0=mu, sigma=sigma)
    elif spec.kind == "ewma":
        z_det = EWMA(lam=p["lam"], L=1e300, mu0=mu, sigma=sigma)
    elif spec.kind == "variance":
        z_det = VarianceCUSUM(ratio=p["ratio"], h=1e300, two_sided=True, mu0=mu, sigma=sigma)
    else:  # pragma: no cover - specs are validated by name
        raise ValueError(f"unknown detector kind {spec.kind!r}")
    return z_det.run(x).statistic, None


def _first_crossings(stat: np.ndarray, grid: np.ndarray, start: int) -> np.ndarray:
    """Index (from ``start``) of the first sample exceeding each threshold; -1 if none."""
    seg = stat[start:]
    if seg.size == 0:
        return np.full(grid.size, -1)
    cm = np.maximum.accumulate(seg)
    idx = np.searchsorted(cm, grid, side="right")
    return np.where(idx < seg.size, idx, -1)


def run_chunk(task: tuple[BenchmarkConfig, int, int, int]) -> dict[str, Any]:
    """Simulate and analyse runs ``[lo, hi)`` of scenario number ``j``: ``(config, j, lo, hi)``.

    Returns plain arrays (picklable for processes and Dask): per detector the first-crossing
    indices over its grid before and after the fault onset, and nominal reversion times.
    """
    import numba

    from ..residuals import leakage_residual
    from ..simulator import simulate_batch

    cfg, j, lo, hi = task
    sc = cfg.scenarios[j]
    dt = PAPER.dt
    prm = plant_parameters()
    threads = numba.get_num_threads()
    # One core per task: parallelism comes from the pool, not from numba threads.
    numba.set_num_threads(1)
    try:
        batch = simulate_batch(
            cfg.duration,
            dt=dt,
            valve=cfg.valve,
            supply=PAPER.supply,
            faults=list(sc.faults),
            params=prm,
            noise=PAPER.noise,
            seeds=[run_seed(cfg.seed, j, i) for i in range(lo, hi)],
        )
        m0 = round(cfg.monitor_start / dt)
        a, b = round(cfg.train[0] / dt), round(cfg.train[1] / dt)
        warm = cfg.window - 1
        onset = min((f.start for f in sc.faults), default=None)
        ends = [f.end if f.end is not None else cfg.duration for f in sc.faults]
        last_end = max(ends, default=None)
        k_on = None if onset is None else round(onset / dt) - m0
        k_end = None if last_end is None else round(last_end / dt) - m0
        n_mon = batch.y2.shape[1] - m0
        out: dict[str, Any] = {"scenario": j, "lo": lo, "hi": hi, "det": {}}
        for spec in cfg.detectors:
            grid = np.asarray(spec.grid)
            before = np.full((hi - lo, grid.size), -1, dtype=np.int64)
            after = np.full((hi - lo, grid.size), -1, dtype=np.int64)
            nominal = np.full((hi - lo, 3), np.nan)  # delay, reversion, false alarm (0/1)
            out["det"][spec.name] = {"before": before, "after": after, "nominal": nominal}
        for r in range(hi - lo):
            res = leakage_residual(
                batch.y2[r], batch.u1[r], batch.u2[r], prm, noise_std=PAPER.pressure_std
            ).values
            mu = float(res[a:b].mean())
            sigma = float(res[a:b].std(ddof=1))
            x = res[m0:]
            cache: dict[float, Any] = {}
            for spec in cfg.detectors:
                stat, level = _statistics(spec, x, mu, sigma, cfg.window, cache)
                # GLRT warm-up samples carry a statistic of 0; counting from their end keeps
                # the monitored time equal for all detectors.
                stat = stat.copy()
                stat[:warm] = -np.inf
                grid = np.asarray(spec.grid)
                d = out["det"][spec.name]
                end_pre = n_mon if k_on is None else k_on
                fc = _first_crossings(stat[:end_pre], grid, warm)
                d["before"][r] = fc
                if k_on is not None and k_end is not None:
                    d["after"][r] = _first_crossings(stat[:k_end], grid, k_on)
                nom = float(spec.nominal)
                pre = stat[warm:end_pre]
                d["nominal"][r, 2] = float(pre.size > 0 and pre.max() > nom)
                if k_on is not None and k_end is not None:
                    hit = np.flatnonzero(stat[k_on:k_end] > nom)
                    if hit.size:
                        d["nominal"][r, 0] = hit[0] * dt
                        if spec.reverts and level is not None:
                            off = np.flatnonzero(~level[k_end:])
                            d["nominal"][r, 1] = off[0] * dt if off.size else np.inf
        out["monitored_samples_pre"] = (n_mon if k_on is None else k_on) - warm
        out["fault_samples"] = 0 if k_on is None or k_end is None else k_end - k_on
        return out
    finally:
        numba.set_num_threads(threads)


def _tasks(cfg: BenchmarkConfig) -> list[tuple[BenchmarkConfig, int, int, int]]:
    out = []
    for j in range(len(cfg.scenarios)):
        for lo in range(0, cfg.runs, cfg.chunk_size):
            out.append((cfg, j, lo, min(cfg.runs, lo + cfg.chunk_size)))
    return out


def _execute(
    tasks: list[tuple[BenchmarkConfig, int, int, int]],
    workers: int | None,
    scheduler: str | None,
    progress: bool,
) -> list[dict[str, Any]]:
    from tqdm.auto import tqdm

    bar = tqdm(
        total=sum(t[3] - t[2] for t in tasks), desc="benchmark", unit="run", disable=not progress
    )
    results: list[dict[str, Any]] = []
    try:
        if scheduler is not None:
            from distributed import Client, as_completed

            with Client(scheduler) as client:
                futs = client.map(run_chunk, tasks, pure=False)
                for fut in as_completed(futs):
                    r = fut.result()
                    results.append(r)
                    bar.update(r["hi"] - r["lo"])
        elif workers == 1:
            for t in tasks:
                r = run_chunk(t)
                results.append(r)
                bar.update(r["hi"] - r["lo"])
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor
            from concurrent.futures import as_completed as done

            # spawn: numba's thread pool is not fork-safe once the parent has used it.
            with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
                futs = [ex.submit(run_chunk, t) for t in tasks]
                for f in done(futs):
                    r = f.result()
                    results.append(r)
                    bar.update(r["hi"] - r["lo"])
    finally:
        bar.close()
    results.sort(key=lambda r: (r["scenario"], r["lo"]))
    return results


@dataclass(frozen=True)
class BenchmarkResult:
    """Tables of a benchmark.

    Attributes
    ----------
    runs : DataFrame
        Per (scenario, run, detector) at the nominal threshold: ``delay_s``, ``reversion_s``,
        ``false_alarm`` (an alarm before the onset / in the whole monitored fault-free time).
    roc : DataFrame
        Per (scenario, detector, threshold): ``p_detect`` (alarm between the onset and the
        last fault end), ``p_false_alarm`` (fault-free runs with an alarm), ``mean_delay_s``,
        ``false_alarms_per_hour`` and ``arl0_s`` (censored-exponential estimate from the
        fault-free runs' first alarms).
    summary : DataFrame
        Per (scenario, detector) at the nominal threshold.
    arl : DataFrame
        In-control ARL per detector at the nominal threshold with its 95 % interval.
    config : BenchmarkConfig
    elapsed : float
        Wall time of the runs, s.
    """

    runs: pd.DataFrame
    roc: pd.DataFrame
    summary: pd.DataFrame
    arl: pd.DataFrame
    config: BenchmarkConfig
    elapsed: float

    def summary_text(self) -> str:
        """The summary table for the terminal."""
        cols = [
            "scenario",
            "detector",
            "threshold",
            "p_detect",
            "mean_delay_s",
            "mean_reversion_s",
            "p_false_alarm",
            "arl0_s",
        ]
        with pd.option_context("display.width", 140, "display.max_rows", 500):
            return self.summary[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}")


def _tables(cfg: BenchmarkConfig, chunks: list[dict[str, Any]], elapsed: float) -> BenchmarkResult:
    from detectors import arl_estimate

    dt = PAPER.dt
    by_scen: dict[int, list[dict[str, Any]]] = {}
    for c in chunks:
        by_scen.setdefault(c["scenario"], []).append(c)
    ff = next(j for j, s in enumerate(cfg.scenarios) if s.fault_free)
    run_rows, roc_rows, sum_rows, arl_rows = [], [], [], []
    cat: dict[tuple[int, str], dict[str, np.ndarray]] = {}
    for j, cs in by_scen.items():
        for spec in cfg.detectors:
            cat[(j, spec.name)] = {
                k: np.concatenate([c["det"][spec.name][k] for c in cs])
                for k in ("before", "after", "nominal")
            }
    pre_samples = {j: cs[0]["monitored_samples_pre"] for j, cs in by_scen.items()}
    for spec in cfg.detectors:
        grid = np.asarray(spec.grid)
        f0 = cat[(ff, spec.name)]["before"]
        n0 = pre_samples[ff]
        alarmed = f0 >= 0
        p_fa = alarmed.mean(axis=0)
        # Censored exponential ARL: total monitored time until the first alarm / alarms.
        lengths = np.where(alarmed, f0 + 1, n0)
        total_s = lengths.sum(axis=0) * dt
        n_alarm = alarmed.sum(axis=0)
        with np.errstate(divide="ignore"):
            arl0 = np.where(n_alarm > 0, total_s / np.maximum(n_alarm, 1), np.inf)
            far = n_alarm / (total_s / 3600.0)
        k_nom = int(np.argmin(np.abs(grid - spec.nominal)))
        nom_alarm = cat[(ff, spec.name)]["nominal"][:, 2].astype(bool)
        nom_len = np.where(alarmed[:, k_nom], f0[:, k_nom] + 1, n0)
        est = arl_estimate(nom_len, 0.95, censored=~nom_alarm) if nom_len.size >= 2 else None
        if est is not None:
            row = est.iloc[0].to_dict()
            arl_rows.append(
                {
                    "detector": spec.name,
                    "threshold": spec.nominal,
                    "arl_s": row["arl"] * dt,
                    "ci_low_s": row["ci_low"] * dt,
                    "ci_high_s": row["ci_high"] * dt,
                    "n_runs": row["n_runs"],
                    "n_alarms": row["n_alarms"],
                    "method": row["method"],
                }
            )
        for j, sc in enumerate(cfg.scenarios):
            c = cat[(j, spec.name)]
            nom = c["nominal"]
            for r in range(nom.shape[0]):
                run_rows.append(
                    {
                        "scenario": sc.name,
                        "run": r,
                        "detector": spec.name,
                        "threshold": spec.nominal,
                        "delay_s": nom[r, 0],
                        "reversion_s": nom[r, 1],
                        "false_alarm": bool(nom[r, 2]),
                    }
                )
            if sc.fault_free:
                p_d = np.full(grid.size, np.nan)
                delay = np.full(grid.size, np.nan)
            else:
                aft = c["after"]
                p_d = (aft >= 0).mean(axis=0)
                with np.errstate(invalid="ignore"):
                    delay = np.where(aft >= 0, aft * dt, np.nan)
                    delay = np.array(
                        [np.nanmean(col) if np.isfinite(col).any() else np.nan for col in delay.T]
                    )
            for k, thr in enumerate(grid):
                roc_rows.append(
                    {
                        "scenario": sc.name,
                        "detector": spec.name,
                        "threshold": thr,
                        "p_detect": p_d[k],
                        "p_false_alarm": p_fa[k],
                        "mean_delay_s": delay[k],
                        "false_alarms_per_hour": far[k],
                        "arl0_s": arl0[k],
                    }
                )
            det = nom[:, 0]
            rev = nom[:, 1]
            sum_rows.append(
                {
                    "scenario": sc.name,
                    "kind": sc.kind,
                    "detector": spec.name,
                    "threshold": spec.nominal,
                    "runs": nom.shape[0],
                    "p_detect": np.nan if sc.fault_free else float(np.isfinite(det).mean()),
                    "mean_delay_s": float(np.nanmean(det)) if np.isfinite(det).any() else np.nan,
                    "median_delay_s": float(np.nanmedian(det))
                    if np.isfinite(det).any()
                    else np.nan,
                    "mean_reversion_s": (
                        float(np.mean(rev[np.isfinite(rev)])) if np.isfinite(rev).any() else np.nan
                    ),
                    "p_false_alarm": float(nom[:, 2].mean()),
                    "arl0_s": arl0[k_nom],
                }
            )
    return BenchmarkResult(
        pd.DataFrame(run_rows),
        pd.DataFrame(roc_rows),
        pd.DataFrame(sum_rows),
        pd.DataFrame(arl_rows),
        cfg,
        elapsed,
    )


def run_benchmark(
    config: BenchmarkConfig,
    *,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> BenchmarkResult:
    """Run the benchmark locally (process pool; ``workers=1`` in-process) or on Dask.

    Parameters
    ----------
    config : BenchmarkConfig
    out : path, optional
        Output directory for CSV, Parquet and PNG (checked before any run).
    force : bool
        Replace existing results in ``out``.
    workers : int, optional
        Local processes (default ``os.cpu_count()``); ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``distributed.Client(scheduler)``).
    progress : bool
        tqdm progress bar on stderr.
    """
    from ._output import check_output_dir, output_dir

    if not isinstance(config, BenchmarkConfig):
        raise ValueError(f"config must be a BenchmarkConfig, got {config!r}")
    if out is not None:
        check_output_dir(out, force)
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    nw = workers if workers is not None else (os.cpu_count() or 1)
    t0 = time.perf_counter()
    chunks = _execute(_tasks(config), nw, scheduler, progress)
    elapsed = time.perf_counter() - t0
    res = _tables(config, chunks, elapsed)
    if out is not None:
        with output_dir(out, force) as tmp:
            for name in ("runs", "roc", "summary", "arl"):
                frame = getattr(res, name)
                frame.to_csv(tmp / f"{name}.csv", index=False)
                frame.to_parquet(tmp / f"{name}.parquet", index=False)
            _figures(res, tmp)
            (tmp / "summary.txt").write_text(res.summary_text() + "\n")
    return res


def _figures(res: BenchmarkResult, tmp: Path) -> None:
    from matplotlib.figure import Figure

    faulty = [s for s in res.config.scenarios if not s.fault_free]
    ncol = min(3, max(1, len(faulty)))
    nrow = max(1, math.ceil(len(faulty) / ncol))
    for what, xk, yk, xlab, ylab, fname in (
        (
            "ROC",
            "p_false_alarm",
            "p_detect",
            "P_FA (fault-free runs with an alarm)",
            "P_D",
            "roc.png",
        ),
        (
            "delay",
            "false_alarms_per_hour",
            "mean_delay_s",
            "false alarms per hour",
            "mean detection delay [s]",
            "delay_vs_far.png",
        ),
    ):
        fig = Figure(figsize=(4.2 * ncol, 3.4 * nrow), layout="constrained")
        axs = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
        for ax, sc in zip(axs, faulty, strict=False):
            sub = res.roc[res.roc["scenario"] == sc.name]
            for det, g in sub.groupby("detector", sort=False):
                g = g.sort_values(xk)
                ax.plot(g[xk], g[yk], ".-", ms=3, lw=0.8, label=det)
            ax.set_title(f"{what}: {sc.name}", fontsize=9)
            ax.set_xlabel(xlab, fontsize=8)
            ax.set_ylabel(ylab, fontsize=8)
            if what == "delay":
                ax.set_xscale("symlog", linthresh=1.0)
        for ax in axs[len(faulty) :]:
            ax.set_visible(False)
        axs[0].legend(fontsize=7)
        fig.savefig(tmp / fname, dpi=100)
    fig = Figure(figsize=(7, 3.5), layout="constrained")
    ax = fig.subplots()
    a = res.arl
    # With no alarm the ARL is censored (inf): draw the interval's lower end only.
    ax.bar(a["detector"], a["ci_low_s"], color="0.8", label="95 % lower bound")
    fin = np.isfinite(a["arl_s"].to_numpy())
    ax.plot(a["detector"][fin], a["arl_s"][fin], "o", color="tab:red", label="estimate")
    ax.set_ylabel("in-control ARL at nominal threshold [s]")
    ax.legend(fontsize=8)
    ax.tick_params(axis="x", labelsize=7, rotation=20)
    fig.savefig(tmp / "arl.png", dpi=100)
