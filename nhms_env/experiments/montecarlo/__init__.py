"""Monte Carlo comparison of change detectors on the NHMS leakage residual.

Every run: simulate, compute the leakage residual, estimate the in-control mean and standard
deviation on a training segment of the same run, and run every detector on the monitoring
segment. A detector with ``threshold_crossing`` runs once with its threshold at ``inf``; the
first alarm at threshold ``c`` is then the first sample where the statistic exceeds ``c``, so
one pass per run gives the whole threshold grid: ROC (P_D against P_FA), detection delay
against false-alarm rate, in-control ARL, and, at the nominal threshold, reversion times. An
alarm before the onset is a false alarm, never a detection: a restarting detector is
restarted after it, a level alarm must rise anew after the onset (docs/benchmark.md, "How a
run is scored").

Any detector the registry can build runs here (:func:`detectors.make_detector`: a built-in
name, ``"package.module:Class"``, an entry point of ``nhms.detectors``); see
:class:`DetectorSpec` for its grid, nominal threshold and in-control estimates.

Seeds: run ``i`` of scenario ``j`` uses ``SeedSequence(seed, spawn_key=(j, i))``, so results do
not depend on chunking, worker count or backend (local processes or Dask), and the chunks that
finished before a cluster was lost are kept beside the output and resumed (``resume=True``).

Plant-model mismatch (``BenchmarkConfig(plant_uncertainty=...)``, ``nhms benchmark
--plant-uncertainty cL=0.1,flow_gain=0.05 [--plant-offset cL=0.05]``): each run's true plant is
drawn from ``plant_seed`` of its seed (the same noise with and without uncertainty) while the
residual and the detectors keep the nominal model, as on a real rig. The ``plants`` table
reports every run's drawn plant and its in-control residual. By default the detectors get each
run's in-control mean and sd from its own training segment, which absorbs a constant mismatch;
``in_control_from="model"`` (``--in-control-from model``) gives them the nominal model's
instead, as a rig configured from the model (:mod:`._in_control`).

What the detectors are compared on: the Eq. (28) leakage residual at the configured valve
opening. At the default, 1.6e-3 m (the opening at which the reproduction matches the paper's
SNR), Eq. (29)'s linearisation does not hold: the residual is valid on about 0.2 % of the
samples and far from Gaussian (excess kurtosis about -1.1). The summary, ``summary.txt`` and
``README.md`` of every result state the measured valid fraction and kurtosis; ``valve=2e-4``
is a valid operating point (valid everywhere, kurtosis about 0).

The modules, one job each:

``_specs`` / ``_spec_parse``
    :class:`DetectorSpec` and the benchmark's own detectors / specs of any registry detector
    and ``NAME[@THRESHOLD]`` parsing;
``_resolve``
    spec -> factory and contract attributes, through the detector registry;
``_config``
    :class:`BenchmarkConfig` (with the memory estimate), seeds and the chunk list;
``_chunk`` / ``_passes``
    the chunk runner: simulation and residuals / one run's detector passes and scores;
``_plants`` / ``_in_control``
    the drawn plants and the in-control residual statistics (the ``plants`` table) / the
    in-control mean and sd the detectors get (per run, or the nominal model's);
``_backends`` / ``_scheduler``
    in-process, local processes, Dask (interrupts, lost clusters) / connecting to Dask;
``_checkpoint``
    finished chunks kept for ``resume``;
``_tables`` / ``_result`` / ``_readme``
    the tables / :class:`BenchmarkResult` (summary, frames, figures, files) / the output
    directory's ``README.md``;
``_equal_arl`` / ``_equal_table``
    the comparison at equal in-control ARL (``BenchmarkConfig(arl0_s=...)``, ``nhms
    benchmark --arl0 SECONDS``): every detector calibrated to the same ARL0 and that ARL0
    measured (:func:`calibrate_detectors`, through :func:`detectors.calibrate_arl` and
    :func:`detectors.measure_arl0`) / its table, text and figure (:class:`EqualARL`);
``_run``
    :func:`run_benchmark`, which ties them together, and the steps it shares with
    ``active.run_active`` (the checks before any work, the checkpoint's refusal, the write-out).

At equal ARL the calibrated thresholds are added to the detectors' grids, so the runs give
their first alarms from the same passes as every grid threshold's (docs/benchmark.md).
"""

from ._backends import NO_WORKER_TIMEOUT
from ._chunk import run_chunk
from ._config import ARL0_SAMPLES, MAX_ARL0_S, MAX_RESULT_BYTES, BenchmarkConfig, run_seed
from ._equal_arl import DetectorCalibration, StatisticNoise, calibrate_detectors
from ._equal_table import EQUAL_ARL_COLUMNS, EqualARL
from ._result import BenchmarkResult
from ._run import BenchmarkIncompleteError, run_benchmark
from ._scheduler import CONNECT_TIMEOUT
from ._spec_parse import detector_spec, parse_detectors
from ._specs import DETECTOR_ALIASES, DETECTORS, DetectorSpec, benchmark_detectors

__all__ = [
    "ARL0_SAMPLES",
    "CONNECT_TIMEOUT",
    "DETECTORS",
    "DETECTOR_ALIASES",
    "EQUAL_ARL_COLUMNS",
    "MAX_ARL0_S",
    "MAX_RESULT_BYTES",
    "NO_WORKER_TIMEOUT",
    "BenchmarkConfig",
    "BenchmarkIncompleteError",
    "BenchmarkResult",
    "DetectorCalibration",
    "DetectorSpec",
    "EqualARL",
    "StatisticNoise",
    "benchmark_detectors",
    "calibrate_detectors",
    "detector_spec",
    "parse_detectors",
    "run_benchmark",
    "run_chunk",
    "run_seed",
]
