"""What a benchmark runs: runs, seeds, scenarios, detectors, timing of the segments, the
plant-model mismatch, and what that costs in memory (refused up front above
:data:`MAX_RESULT_BYTES`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._validate import number, whole_number
from ...uncertainty import UNCERTAIN_NAMES, PlantUncertainty
from ..scenarios import BENCHMARK_SCENARIOS, PAPER, Scenario
from ._spec_parse import parse_detectors, parse_names
from ._specs import DetectorSpec, benchmark_detectors

__all__ = [
    "ARL0_SAMPLES",
    "IN_CONTROL_FROM",
    "MAX_ARL0_S",
    "MAX_RESULT_BYTES",
    "NOISE_COLUMNS",
    "RESIDUAL_COLUMNS",
    "BenchmarkConfig",
    "Task",
    "run_seed",
    "tasks",
]

#: The results of every run are held in memory until the tables are built: per run, scenario
#: and detector two first-alarm indices per grid threshold and one row of the per-run table.
#: Larger benchmarks are refused before any work (split them by scenario or detector).
MAX_RESULT_BYTES = 2 * 2**30
_ROW_BYTES = 160  # one per-run table row (7 columns) and its CSV/Parquet copies
_PLANT_ROW_BYTES = 120  # one plants-table row: scenario, run, and its copies
#: Per-run statistics of the in-control residual (training segment) in the plants table.
RESIDUAL_COLUMNS = ("train_mean", "train_std", "valid_fraction", "excess_kurtosis")
NOISE_COLUMNS = ("pressure_std", "position_std")
#: Where the detectors' in-control mean and sd come from (:mod:`._in_control`).
IN_CONTROL_FROM = ("training", "model")
#: Longest in-control ARL a comparison at equal ARL may ask for, s (11.6 days; beyond it the
#: tail extrapolation would reach far past anything validated against direct simulation).
MAX_ARL0_S = 1e6
#: Default simulation budget of each detector's calibration, and again of its measurement,
#: samples (docs/benchmark.md: what it costs and how precise it is).
ARL0_SAMPLES = 1e7


def _count(v: Any, name: str, minimum: int) -> int:
    what = "a positive integer" if minimum == 1 else "a non-negative integer"
    return whole_number(name, v, what, lambda x: x >= minimum)


def run_seed(seed: int, scenario: int, run: int) -> np.random.SeedSequence:
    """The seed of run ``run`` of scenario number ``scenario`` (independent of chunking).

    Raises
    ------
    ValueError
        If an argument is not a non-negative integer.
    """
    return np.random.SeedSequence(
        _count(seed, "seed", 0),
        spawn_key=(_count(scenario, "scenario", 0), _count(run, "run", 0)),
    )


def _human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run.

    Parameters
    ----------
    runs : int
        Runs per scenario.
    seed : int
        Master seed (non-negative).
    scenarios : tuple of Scenario
        Must include a fault-free one (false alarms, P_FA, ARL).
    detectors : tuple of DetectorSpec, optional
        Default: the benchmark's own (:func:`benchmark_detectors` with ``window``).
    valve : float
        Constant valve opening, m.
    duration : float
        Run length, s.
    train : (float, float)
        Training segment for the in-control mean and sigma, s.
    monitor_start : float
        Start of monitoring, s (every detector is scored from the end of the windowed GLRT's
        warm-up, ``window - 1`` samples later).
    window : int
        Eq. (40) window, samples.
    chunk_size : int
        Runs per task.
    plant_uncertainty : PlantUncertainty, mapping or str, optional
        The true plant of every run is drawn around the nominal model
        (:class:`~nhms_env.PlantUncertainty`: relative standard deviations such as
        ``{"cL": 0.1, "flow_gain": 0.05}`` or ``"cL=0.1,flow_gain=0.05"``, or an instance
        with fixed offsets) from ``plant_seed`` of the run's seed, so run ``i`` sees the same
        noise with and without uncertainty. The residual generator and the detectors keep
        the nominal model, as on a real rig. Default None: the plant is the model. Stored as
        a :class:`~nhms_env.PlantUncertainty` (one that perturbs nothing as None).
    in_control_from : {"training", "model"}
        Where the detectors' in-control mean and standard deviation come from: each run's
        own training segment (default; re-calibrates every run, so a constant mismatch is
        absorbed), or the nominal model's, estimated once from simulated nominal runs (the
        detectors configured from the model, as on a rig whose plant is not the model). See
        :mod:`._in_control`.
    arl0_s : float, optional
        Compare the detectors at equal in-control ARL: calibrate every detector's threshold
        to this ARL0 (seconds at the benchmark's 1 kHz, in (0, :data:`MAX_ARL0_S`]), measure
        the ARL0 it actually has, and table detection probability and mean delay per
        scenario at that threshold (``BenchmarkResult.equal_arl``; :mod:`._equal_arl`).
        Default None: no calibration.
    arl0_max_samples : float
        Simulated in-control samples per detector for its calibration, and as many again
        for the measurement of its ARL0 (``max_samples`` of :func:`detectors.calibrate_arl`
        and :func:`detectors.measure_arl0`); at least 1e5.

    Raises
    ------
    ValueError
        For any inconsistent value, and when the results would need more than
        :data:`MAX_RESULT_BYTES` of memory.
    """

    runs: int = 200
    seed: int = 0
    scenarios: tuple[Scenario, ...] = BENCHMARK_SCENARIOS
    detectors: tuple[DetectorSpec, ...] | None = None
    valve: float = 1.6e-3
    duration: float = PAPER.duration
    train: tuple[float, float] = (1.0, 10.0)
    monitor_start: float = 10.0
    window: int = PAPER.window
    chunk_size: int = 25
    plant_uncertainty: PlantUncertainty | Mapping[str, float] | str | None = None
    in_control_from: str = "training"
    arl0_s: float | None = None
    arl0_max_samples: float = ARL0_SAMPLES

    def __post_init__(self) -> None:
        self._check_arl0()
        if self.in_control_from not in IN_CONTROL_FROM:
            raise ValueError(
                f"in_control_from must be one of {IN_CONTROL_FROM}, got {self.in_control_from!r}"
            )
        unc = self.plant_uncertainty
        if unc is not None:
            unc = PlantUncertainty.parse(unc)
            object.__setattr__(self, "plant_uncertainty", None if unc.is_exact else unc)
        for name in ("runs", "chunk_size", "window"):
            object.__setattr__(self, name, _count(getattr(self, name), name, 1))
        object.__setattr__(self, "seed", _count(self.seed, "seed", 0))
        self._check_scenarios()
        if self.detectors is None:
            object.__setattr__(self, "detectors", benchmark_detectors(self.window))
        self._check_detectors()
        number("valve", self.valve, "an opening in (0, 1e-2] m", lambda v: 0.0 < v <= 1e-2)
        self._check_timing()
        need = self.result_bytes
        if need > MAX_RESULT_BYTES:
            raise ValueError(
                f"runs={self.runs} x {len(self.scenarios)} scenarios x {len(self.specs)} "
                f"detectors needs about {_human(need)} of results in memory; the limit is "
                f"{_human(MAX_RESULT_BYTES)}: use fewer runs (at most about "
                f"{self.max_runs} here) or split the benchmark by scenario or detector"
            )

    def _check_arl0(self) -> None:
        a = self.arl0_s
        if a is not None:
            what = (
                f"an in-control ARL in seconds from {2 * PAPER.dt:g} (two samples) to "
                f"{MAX_ARL0_S:g} (11.6 days)"
            )
            a = number("arl0_s (--arl0)", a, what, lambda v: 2 * PAPER.dt <= v <= MAX_ARL0_S)
            object.__setattr__(self, "arl0_s", a)
        b = number(
            "arl0_max_samples (--arl0-samples)",
            self.arl0_max_samples,
            "a finite number of samples >= 1e5",
            lambda v: 1e5 <= v < math.inf,
        )
        object.__setattr__(self, "arl0_max_samples", b)

    def _check_scenarios(self) -> None:
        if not isinstance(self.scenarios, tuple) or not self.scenarios:
            raise ValueError("scenarios must be a non-empty tuple of Scenario")
        if not all(isinstance(s, Scenario) for s in self.scenarios):
            raise ValueError("scenarios must be a non-empty tuple of Scenario")
        names = [s.name for s in self.scenarios]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"scenarios: {dup} listed twice; list each scenario once")
        if not any(s.fault_free for s in self.scenarios):
            raise ValueError("scenarios must include a fault-free one (false alarms, P_FA, ARL)")

    def _check_detectors(self) -> None:
        d = self.detectors
        if not isinstance(d, tuple) or not d or not all(isinstance(s, DetectorSpec) for s in d):
            raise ValueError("detectors must be a non-empty tuple of DetectorSpec")
        names = [s.name for s in d]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"detectors: {dup} listed twice; list each detector once")

    def _check_timing(self) -> None:
        a, b = self.train
        if not 0.0 <= a < b <= self.monitor_start < self.duration:
            raise ValueError(
                "need 0 <= train[0] < train[1] <= monitor_start < duration, got "
                f"train={self.train}, monitor_start={self.monitor_start}, "
                f"duration={self.duration}"
            )
        warm_end = self.monitor_start + self.window * PAPER.dt
        for s in self.scenarios:
            for f in s.faults:
                if f.start < warm_end:
                    raise ValueError(
                        f"scenario {s.name!r}: faults must start after the monitoring warm-up "
                        f"({warm_end:g} s)"
                    )

    # PlantUncertainty holds read-only mappings, which pickle cannot copy: workers and
    # checkpoints get plain dicts and rebuild it.
    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        unc = state.get("plant_uncertainty")
        if unc is not None:
            state["plant_uncertainty"] = (dict(unc.std), dict(unc.offset))
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        unc = state.get("plant_uncertainty")
        if isinstance(unc, tuple):
            state = {**state, "plant_uncertainty": PlantUncertainty(std=unc[0], offset=unc[1])}
        self.__dict__.update(state)

    @property
    def uncertainty(self) -> PlantUncertainty | None:
        """``plant_uncertainty`` as stored (a PlantUncertainty, or None for the nominal plant)."""
        unc = self.plant_uncertainty
        assert unc is None or isinstance(unc, PlantUncertainty)
        return unc

    @property
    def drawn_names(self) -> tuple[str, ...]:
        """The plant quantities drawn per run (uncertain or offset), in draw order; the noise
        levels are always reported (:data:`NOISE_COLUMNS`)."""
        unc = self.uncertainty
        if unc is None:
            return ()
        return tuple(
            n
            for n in UNCERTAIN_NAMES
            if n not in NOISE_COLUMNS and (unc.std.get(n, 0.0) or unc.offset.get(n, 0.0))
        )

    @property
    def plant_columns(self) -> tuple[str, ...]:
        """Columns of a run's row in the plants table (after ``scenario`` and ``run``)."""
        return (*self.drawn_names, *NOISE_COLUMNS, *RESIDUAL_COLUMNS)

    @property
    def specs(self) -> tuple[DetectorSpec, ...]:
        """The detectors (never None after construction)."""
        assert self.detectors is not None
        return self.detectors

    @property
    def result_bytes(self) -> float:
        """Estimated memory of the per-run results and tables, bytes."""
        per_run = sum(16 * len(s.grid) + 24 + _ROW_BYTES for s in self.specs)
        per_run += 16 * len(self.plant_columns) + _PLANT_ROW_BYTES
        return float(self.runs) * len(self.scenarios) * per_run

    @property
    def max_runs(self) -> int:
        """The most runs per scenario within :data:`MAX_RESULT_BYTES`."""
        return max(1, math.floor(MAX_RESULT_BYTES * self.runs / max(self.result_bytes, 1.0)))

    @classmethod
    def from_names(
        cls,
        *,
        scenarios: str | Sequence[str] | None = None,
        detectors: str | Sequence[str] | None = None,
        **kw: Any,
    ) -> BenchmarkConfig:
        """Build from comma-separated (or listed) scenario and detector names.

        Detector names are those of :func:`parse_detectors`: the benchmark's own, any
        registry spec (``package.module:Class``, a registered name, an entry point), each
        optionally ``@THRESHOLD``. A fault-free scenario is added if none is listed.

        Raises
        ------
        ValueError
            For unknown or repeated names, and for any invalid setting.
        """
        sc = BENCHMARK_SCENARIOS
        if scenarios is not None:
            names = parse_names(scenarios, "scenarios")
            known = {s.name: s for s in BENCHMARK_SCENARIOS}
            bad = [n for n in names if n not in known]
            if bad:
                raise ValueError(f"--scenarios: unknown {bad}; known: {sorted(known)}")
            sc = tuple(known[n] for n in names)
            if not any(s.fault_free for s in sc):
                sc = (known["fault_free"], *sc)
        de = None
        if detectors is not None:
            window = kw.get("window", PAPER.window)
            de = parse_detectors(detectors, window=_count(window, "window", 1))
        return cls(scenarios=sc, detectors=de, **kw)


Task = tuple[BenchmarkConfig, int, int, int]


def tasks(cfg: BenchmarkConfig) -> list[Task]:
    """``(config, scenario number, first run, end run)`` for every chunk, in order."""
    out = []
    for j in range(len(cfg.scenarios)):
        for lo in range(0, cfg.runs, cfg.chunk_size):
            out.append((cfg, j, lo, min(cfg.runs, lo + cfg.chunk_size)))
    return out
