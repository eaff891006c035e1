"""The ``nhms`` command line: reproduce, simulate, validate, detect, benchmark.

Each subcommand is a thin layer over a function of :mod:`nhms_env.experiments` and prints what
that function returns. Exit status and standard error follow one contract:

* 0: success; the results are in ``--out``;
* 2: a user error (bad arguments, a malformed or unreadable file, an existing output directory
  without ``--force``): one line on stderr, ``--out`` as it was;
* 130 / 143: interrupted by SIGINT (Ctrl-C) / SIGTERM, at any moment: one line on stderr,
  ``--out`` as it was and no temporary directory left behind;
* 1: an unexpected internal error, which is a bug in nhms: one line on stderr (the traceback
  too when the environment variable ``NHMS_DEBUG`` is set to a non-empty value).

Results are written into a hidden temporary directory and moved into place only after the
command has printed its last line and no interrupt was received
(:func:`nhms_env.experiments._output.staged_outputs`). The console script enters through
:func:`console_main` (from the small ``_nhms_launcher`` module, which guards the imports).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = ["build_parser", "console_main", "main"]

#: Option values that are numbers although they start with "-" (argparse's own test misses
#: "-1e-3", "-inf" and "-.5e2", and then reads them as unknown options).
_NEGATIVE_NUMBER = re.compile(r"^-(\d[\d_]*\.?\d*|\.\d+)(e[-+]?\d+)?$|^-(inf|infinity|nan)$", re.I)


class _StoreOnce(argparse._StoreAction):
    """``store``, refusing an option given twice (the last value silently winning hid typos)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        given = namespace.__dict__.setdefault("_nhms_given", set())
        if self.dest in given and self.option_strings:
            parser.error(f"argument {'/'.join(self.option_strings)}: given more than once")
        given.add(self.dest)
        setattr(namespace, self.dest, values)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)

    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse prints the usage too; keep the one-line contract.
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


def _to_number(kind: type, s: str, what: str) -> Any:
    try:
        return kind(s)
    except (ValueError, OverflowError):
        raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}") from None


def _overflow_note(s: str, v: float) -> str:
    # "1e309" reads as inf: say so, or the message would seem to contradict the input.
    return "" if "inf" in s.lower() or math.isnan(v) else " (beyond the largest float, ~1.8e308)"


def _finite(s: str) -> float:
    """A finite real number (NaN and infinities are refused)."""
    v = _to_number(float, s, "a finite number")
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(
            f"expected a finite number, got {s!r}{_overflow_note(s, v)}"
        )
    return float(v)


def _positive(kind: type = float) -> Callable[[str], Any]:
    """A finite number > 0 (or an int > 0 with ``kind=int``)."""
    what = f"a positive {'finite number' if kind is float else kind.__name__}"

    def conv(s: str) -> Any:
        v = _to_number(kind, s, what)
        if not (v > 0 and (kind is not float or math.isfinite(v))):
            note = _overflow_note(s, v) if kind is float and not v < 0 else ""
            raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}{note}")
        return v

    return conv


def _non_negative(s: str) -> float:
    """A finite number >= 0."""
    v = _to_number(float, s, "a finite number >= 0")
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {s!r}")
    return float(v)


def _non_negative_int(s: str) -> int:
    """An integer >= 0."""
    v = _to_number(int, s, "an integer >= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {s!r}")
    return int(v)


def _threshold(s: str) -> float:
    """An alarm threshold: a number > 0, or inf (never alarm; anything above ~1.8e308 is inf)."""
    v = _to_number(float, s, "a positive number or inf")
    if not v > 0:  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"expected a positive number or inf (never alarm), got {s!r}"
        )
    return float(v)


def _add_out(p: argparse.ArgumentParser, default: str | None = None) -> None:
    p.add_argument(
        "--out",
        required=default is None,
        default=default,
        metavar="DIR",
        help="output directory (created; must be empty or absent unless --force)",
    )
    p.add_argument("--force", action="store_true", help="replace existing results in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``nhms`` (exposed for documentation and tests)."""
    parser = _Parser(
        prog="nhms",
        description="Statistical fault diagnosis of hydraulic "
        "cylinders (Choux & Blanke): reproduce the paper, simulate, validate "
        "residuals, detect faults in recordings, benchmark detectors.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Sec. V-VI (figures, REPORT.md, results.json)",
        description="Reproduce the paper's simulated case "
        "(Figs. 6-9), an experiment-like PI-held case (Figs. 10-11) and the "
        "residual validation (Figs. 3-5), with an operating-point search.",
    )
    _add_out(p)
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument(
        "--search-seeds",
        type=int,
        default=3,
        help="runs per grid point of the operating-point search (default 3)",
    )
    p.add_argument(
        "--experiment-seeds",
        type=int,
        default=6,
        help="rigs (plant/model mismatch draws) of the experiment-like case (default 6)",
    )
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="simulate every rig's threshold calibration instead of reading the ones cached "
        "by an earlier run (cache: $NHMS_CACHE_DIR, else ~/.cache/nhms)",
    )

    p = sub.add_parser(
        "simulate",
        help="simulate a recording (CSV/Parquet) of the NHMS",
        description="Simulate the NHMS at rest with a constant valve opening "
        "and write a recording with the documented columns time, position, "
        "pressure, valve, supply (+ fault_active, pL, cL).",
    )
    _add_out(p)
    p.add_argument("--duration", type=_positive(), default=20.0, help="s (default 20)")
    p.add_argument("--dt", type=_positive(), default=1e-3, help="sample interval, s")
    p.add_argument("--valve", type=_finite, default=1.6e-3, help="valve opening, m")
    p.add_argument("--supply", type=_positive(), default=80.0, help="supply pressure, bar")
    p.add_argument("--base-leakage", type=_finite, default=0.19, help="plant c_L, cm^3/s/bar")
    p.add_argument(
        "--leak",
        action="append",
        default=[],
        metavar="START,SIZE[,END[,RAMP]]",
        help="leakage fault (s, cm^3/s/bar, s, s); repeatable",
    )
    p.add_argument("--pressure-std", type=_finite, default=0.0963, help="pressure noise, bar")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--format", choices=("csv", "parquet"), default="csv")

    p = sub.add_parser(
        "validate",
        help="is a recording's residual white Gaussian noise?",
        description="Validate a residual column of a CSV/Parquet recording, or "
        "the leakage residual computed from its pressure, valve and supply "
        "columns (--column residual).",
    )
    p.add_argument("file", metavar="FILE")
    p.add_argument(
        "--column",
        default="residual",
        metavar="NAME",
        help="column to validate; 'residual' (default) uses the file's residual "
        "column or computes the leakage residual",
    )
    p.add_argument(
        "--fs",
        type=_positive(),
        default=None,
        metavar="HZ",
        help="sampling frequency (default: from the time column)",
    )
    p.add_argument(
        "--columns",
        action="append",
        metavar="OLD=NEW",
        help="rename file columns to the documented names; repeatable or comma-separated; "
        'double-quote a name holding spaces, commas or "=": --columns \'"p [bar]"=pressure\'',
    )
    p.add_argument("--alpha", type=_finite, default=0.05, help="significance level")
    _add_out(p)

    p = sub.add_parser(
        "detect",
        help="run the GLRT detectors on a recording",
        description="Compute the leakage residual of a recording and run the "
        "fixed-threshold (Eq. 40) and adaptive (Eq. 41) GLRT detectors.",
    )
    p.add_argument("file", metavar="FILE")
    p.add_argument(
        "--columns",
        action="append",
        metavar="OLD=NEW",
        help="rename file columns to the documented names (as for validate)",
    )
    p.add_argument("--fs", type=_positive(), default=None, metavar="HZ")
    p.add_argument("--window", type=_positive(), default=1.2, help="Eq. (40) window, s")
    p.add_argument("--mode", choices=("sliding", "growing"), default="sliding")
    p.add_argument(
        "--threshold",
        type=_threshold,
        default=None,
        help="fixed threshold of Eq. (40) (default 100); inf never alarms",
    )
    p.add_argument("--delta", type=_positive(), default=50.0)
    p.add_argument("--h", type=_positive(), default=90.0, help="upper bound of Eq. (41) g")
    p.add_argument("--gamma0", type=_finite, default=30.0)
    p.add_argument(
        "--h1",
        type=_threshold,
        default=None,
        help="rising alarm threshold (default 30); inf never alarms",
    )
    p.add_argument(
        "--h2", type=_non_negative, default=None, help="falling threshold (default h1/2)"
    )
    p.add_argument(
        "--calibrate",
        default=None,
        metavar="START:END",
        help="calibrate the thresholds on this fault-free stretch (s of the time column, "
        "START <= time < END, >= 200 samples) to in-control ARL0 --arl0, then detect on the "
        "whole recording at them (AR model of the stretch, bootstrap interval; "
        "docs/calibration.md)",
    )
    p.add_argument(
        "--arl0",
        type=_positive(),
        default=None,
        metavar="SECONDS",
        help="in-control average run length to calibrate to, s (with --calibrate)",
    )
    p.add_argument(
        "--calibrate-for",
        choices=("both", "adaptive", "fixed"),
        default="both",
        help="thresholds --calibrate sets: the adaptive GLRT's h1, the fixed threshold, or "
        "both (default)",
    )
    p.add_argument(
        "--calibration-samples",
        type=_positive(),
        default=15e6,
        metavar="N",
        help="simulated samples per calibrated detector (default 1.5e7; cost is linear)",
    )
    p.add_argument(
        "--calibration-refits",
        type=_non_negative_int,
        default=40,
        metavar="N",
        help="bootstrap refits of the in-control model for the ARL0 interval (default 40; "
        "0: simulation interval only)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the calibration (default 0)")
    _add_out(p)

    p = sub.add_parser(
        "benchmark",
        help="Monte Carlo comparison of detectors",
        description="Seeded Monte Carlo: scenarios x detectors; ROC, delay "
        "against false-alarm rate, ARL, reversion; CSV, Parquet, PNG.",
    )
    _add_out(p)
    p.add_argument("--runs", type=_positive(int), default=200, help="runs per scenario")
    p.add_argument("--seed", type=int, default=0, help="master seed (non-negative)")
    p.add_argument(
        "--scenarios", default=None, help="comma-separated scenario names, each once (default: all)"
    )
    p.add_argument(
        "--detectors",
        default=None,
        metavar="NAME[@THRESHOLD],...",
        help="comma-separated detectors, each once (default: the benchmark's own): "
        "glrt_fixed, glrt_adaptive, cusum, glr_cusum, ewma, variance_cusum, or any registry "
        "spec (package.module:Class, a registered name, an nhms.detectors entry point), whose "
        "grid spans 1/10 to 10 times its nominal threshold; @THRESHOLD sets the nominal "
        "threshold (default: the built-in's, or the detector's default)",
    )
    p.add_argument(
        "--valve",
        type=float,
        default=1.6e-3,
        help="valve opening, m (default 1.6e-3, the reproduction's match of the paper's SNR, "
        "where the residual is valid on ~0.2 %% of the samples and far from Gaussian; 2e-4 "
        "is a valid operating point)",
    )
    p.add_argument(
        "--plant-uncertainty",
        default=None,
        metavar="NAME=SD,...",
        help="draw each run's true plant around the nominal model with these relative "
        "standard deviations (log-normal), e.g. cL=0.1,flow_gain=0.05; names: any "
        "NHMSParameters field, flow_gain, pressure_std, position_std. The residual and the "
        "detectors keep the nominal model",
    )
    p.add_argument(
        "--plant-offset",
        default=None,
        metavar="NAME=OFFSET,...",
        help="fixed relative offsets of the true plant from the nominal model, e.g. cL=0.05 "
        "(a plant leaking 5 %% more than the model); combines with --plant-uncertainty",
    )
    p.add_argument(
        "--in-control-from",
        choices=("training", "model"),
        default="training",
        help="the detectors' in-control mean and sd: each run's own training segment "
        "(default), or the nominal model's, estimated once from simulated nominal runs "
        "(detectors configured from the model, as on a rig whose plant is not the model)",
    )
    p.add_argument(
        "--arl0",
        type=_positive(),
        default=None,
        metavar="SECONDS",
        help="also compare the detectors at equal false-alarm rate: calibrate every detector "
        "to this in-control ARL (seconds at 1 kHz, e.g. 3600), measure the ARL0 it gets, and "
        "table detection probability and mean delay per scenario at that threshold "
        "(equal_arl.csv/.parquet/.png)",
    )
    p.add_argument(
        "--arl0-samples",
        type=_positive(),
        default=None,
        metavar="N",
        help="simulated in-control samples per detector for the calibration, and again for "
        "the measurement (default 1e7; more narrows the intervals at linear cost)",
    )
    p.add_argument(
        "--workers", type=_positive(int), default=None, help="local processes (default: CPU count)"
    )
    p.add_argument("--chunk-size", type=_positive(int), default=25, help="runs per task")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster (e.g. tcp://host:8786)",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=_positive(),
        default=10.0,
        metavar="SECONDS",
        help="how long to wait for the scheduler to answer (default 10)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="finish a benchmark whose workers or cluster were lost: load the finished runs "
        "kept in OUT.checkpoint, compute only the missing ones",
    )
    from ._cli_active import add_parser

    add_parser(sub, _add_out)
    return parser


def _cmd_reproduce(a: argparse.Namespace) -> int:
    from .experiments.reproduce import reproduce

    r = reproduce(
        a.out,
        force=a.force,
        seed=a.seed,
        search_seeds=a.search_seeds,
        experiment_seeds=a.experiment_seeds,
        progress=not a.quiet,
        calibration_cache=not a.no_cache,
    )
    _print(r.summary())
    _print(f"wrote {Path(a.out)}/REPORT.md in {r.elapsed:.1f} s")
    return 0


def _leak_faults(specs: Sequence[str]) -> list[Any]:
    from . import LeakageFault

    faults = []
    for spec in specs:
        try:
            parts = [float(v) for v in spec.split(",")]
        except ValueError:
            raise ValueError(
                f"--leak expects START,SIZE[,END[,RAMP]] numbers, got {spec!r}"
            ) from None
        if not 2 <= len(parts) <= 4:
            raise ValueError(f"--leak expects START,SIZE[,END[,RAMP]], got {spec!r}")
        end = parts[2] if len(parts) > 2 else None
        ramp = parts[3] if len(parts) > 3 else 0.0
        faults.append(LeakageFault(parts[0], parts[1], end, ramp))
    return faults


def _cmd_simulate(a: argparse.Namespace) -> int:
    import numpy as np

    from . import NHMSParameters, SensorNoise, simulate
    from .experiments._output import check_output_dir, output_dir
    from .experiments.recordings import write_recording

    check_output_dir(a.out, a.force)
    tr = simulate(
        a.duration,
        dt=a.dt,
        valve=a.valve,
        supply=a.supply,
        faults=_leak_faults(a.leak),
        params=NHMSParameters.with_base_leakage(a.base_leakage),
        noise=SensorNoise(pressure_std=a.pressure_std),
        seed=a.seed,
    )
    data = {
        "time": tr.t,
        "position": tr.y1,
        "pressure": tr.y2,
        "valve": tr.u1,
        "supply": tr.u2,
        "fault_active": tr.fault_active.astype(np.int8),
        "pL": tr.pL,
        "cL": tr.cL,
    }
    with output_dir(a.out, a.force) as tmp:
        name = f"recording.{a.format}"
        write_recording(tmp / name, data)
        tr.plot().savefig(tmp / "trajectory.png", dpi=110)
    _print(f"wrote {Path(a.out) / name} ({tr.t.size} samples)")
    return 0


def _cmd_validate(a: argparse.Namespace) -> int:
    from .experiments.recordings import parse_column_map, validate_recording

    res = validate_recording(
        a.file,
        a.out,
        column=a.column,
        fs=a.fs,
        columns=parse_column_map(a.columns),
        force=a.force,
        alpha=a.alpha,
    )
    _print(res.summary())
    return 0


def _cmd_detect(a: argparse.Namespace) -> int:
    from .experiments.recordings import detect_recording, parse_column_map

    res = detect_recording(
        a.file,
        a.out,
        columns=parse_column_map(a.columns),
        fs=a.fs,
        force=a.force,
        window=a.window,
        mode=a.mode,
        threshold=a.threshold,
        delta=a.delta,
        h=a.h,
        gamma0=a.gamma0,
        h1=a.h1,
        h2=a.h2,
        calibrate=a.calibrate,
        arl0=a.arl0,
        calibrate_for=a.calibrate_for,
        seed=a.seed,
        calibration_samples=a.calibration_samples,
        calibration_refits=a.calibration_refits,
    )
    _print(res.summary())
    _print(f"wrote {Path(a.out)}")
    return 0


def _cmd_benchmark(a: argparse.Namespace) -> int:
    import logging

    from .experiments.montecarlo import BenchmarkConfig, run_benchmark

    if a.scheduler is not None:
        # A lost cluster is reported in one line; the Dask client would also log a
        # traceback for every failed reconnection (distributed sets levels per logger).
        import distributed  # noqa: F401  (configures its loggers, which are then silenced)

        for name in list(logging.root.manager.loggerDict):
            if name.split(".")[0] == "distributed":
                logging.getLogger(name).setLevel(logging.CRITICAL)
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
    if a.arl0_samples is not None and a.arl0 is None:
        raise ValueError("--arl0-samples applies to the equal-ARL comparison: give --arl0 too")
    cfg = BenchmarkConfig.from_names(
        runs=a.runs,
        seed=a.seed,
        scenarios=a.scenarios,
        detectors=a.detectors,
        valve=a.valve,
        chunk_size=a.chunk_size,
        plant_uncertainty=_plant_uncertainty(a.plant_uncertainty, a.plant_offset),
        in_control_from=a.in_control_from,
        arl0_s=a.arl0,
        **({} if a.arl0_samples is None else {"arl0_max_samples": a.arl0_samples}),
    )
    res = run_benchmark(
        cfg,
        out=a.out,
        force=a.force,
        workers=a.workers,
        scheduler=a.scheduler,
        scheduler_timeout=a.scheduler_timeout,
        resume=a.resume,
        progress=not a.quiet,
    )
    _print(res.summary())
    _print(f"wrote {Path(a.out)} in {res.elapsed:.1f} s")
    return 0


def _cmd_active(a: argparse.Namespace) -> int:
    from ._cli_active import command

    return command(a, _print)


def _plant_uncertainty(std: str | None, offset: str | None) -> Any:
    """``--plant-uncertainty`` and ``--plant-offset`` as one PlantUncertainty (or None)."""
    from .uncertainty import PlantUncertainty

    parts: dict[str, Any] = {}
    for option, text, kw in (
        ("--plant-uncertainty", std, "std"),
        ("--plant-offset", offset, "offset"),
    ):
        if text is None:
            continue
        if not text.strip():
            raise ValueError(f"{option}: give NAME=VALUE pairs, e.g. cL=0.1,flow_gain=0.05")
        given: dict[str, Any] = {kw: text}
        try:
            parts[kw] = dict(getattr(PlantUncertainty(**given), kw))
        except ValueError as exc:
            raise ValueError(f"{option}: {exc}") from None
    return PlantUncertainty(**parts) if parts else None


_COMMANDS = {
    "reproduce": _cmd_reproduce,
    "simulate": _cmd_simulate,
    "validate": _cmd_validate,
    "detect": _cmd_detect,
    "benchmark": _cmd_benchmark,
    "active": _cmd_active,
}


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _say(line: str) -> None:
    """One line on stderr; a closed or broken stderr is not a reason to fail."""
    with contextlib.suppress(Exception):
        print(line, file=sys.stderr, flush=True)


def _print(text: str) -> None:
    """A line on stdout; a reader that closed stdout (``nhms ... | head -1``) stops the output,
    not the run: later lines go to the null device."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        with contextlib.suppress(Exception):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)


@contextlib.contextmanager
def _collected_warnings() -> Iterator[list[warnings.WarningMessage]]:
    """Collect warnings; the caller prints them, one line each, only if the command succeeds."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        yield caught


def _warning_line(command: str, w: warnings.WarningMessage) -> str:
    return f"nhms {command}: warning: {' '.join(str(w.message).split())}"


def _report(exc: BaseException, command: str, guard: Any) -> int:
    """The exit status for ``exc``, after one line on stderr."""
    from ._interrupts import Interrupted

    prefix = f"nhms {command}" if command else "nhms"
    if os.environ.get("NHMS_DEBUG") and not isinstance(exc, KeyboardInterrupt):
        with contextlib.suppress(Exception):
            traceback.print_exception(exc, file=sys.stderr)
    received = getattr(guard, "received", None)
    # A signal that arrived is why the run ended, whatever exception came out of it: an
    # extension module interrupted inside its initialisation reports ImportError, not
    # KeyboardInterrupt (numpy and numba load lazily, inside the command).
    if isinstance(exc, KeyboardInterrupt) or isinstance(received, int):
        sig = exc if isinstance(exc, Interrupted) else Interrupted(received or 2)
        left = "; --out was left as it was" if command else ""
        _say(f"{prefix}: interrupted by {sig.name}{left}")
        return sig.exit_status
    from .simulator import SimulationError

    if isinstance(exc, ValueError | OSError | SimulationError):
        _say(f"{prefix}: error: {_one_line(exc)}")
        return 2
    if isinstance(exc, MemoryError):
        _say(f"{prefix}: error: not enough memory ({_one_line(exc)}); reduce the problem size")
        return 2
    _say(
        f"{prefix}: internal error (a bug in nhms; please report it with the command line): "
        f"{type(exc).__name__}: {_one_line(exc)}"
        + ("" if os.environ.get("NHMS_DEBUG") else "; set NHMS_DEBUG=1 to see the traceback")
    )
    return 1


def _execute(argv: Sequence[str] | None, guard: Any, state: dict[str, str]) -> int:
    from ._interrupts import deferred
    from .experiments._output import staged_outputs

    if guard is not None:
        guard.check()  # a signal during the imports that something swallowed
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, its line already printed)
        return exc.code if isinstance(exc.code, int) else 2
    args.__dict__.pop("_nhms_given", None)
    state["command"] = args.command
    with staged_outputs() as staged, _collected_warnings() as caught:
        status = _COMMANDS[args.command](args)
        if status == 0:
            with deferred():
                # The results go into place only now, and only if no interrupt arrived.
                staged.commit()
                if guard is not None:
                    guard.finish()
                # after the commit: an interrupted or failed run prints its one line only
                for w in caught:
                    _say(_warning_line(args.command, w))
    return status


def _run(argv: Sequence[str] | None, guard: Any) -> int:
    state = {"command": ""}
    try:
        try:
            return _execute(argv, guard, state)
        except BaseException as exc:
            if guard is not None:
                guard.finish()
            return _report(exc, state["command"], guard)
    except KeyboardInterrupt as exc:  # a signal in the first instructions of the report
        return _report(exc, state["command"], guard)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``nhms``; returns the exit status (see the module docstring).

    Called in the main thread, it handles SIGINT and SIGTERM while it runs (and restores the
    previous handlers when it returns).
    """
    from ._interrupts import InterruptGuard

    if threading.current_thread() is not threading.main_thread():
        return _run(argv, None)
    with InterruptGuard() as guard:
        return _run(argv, guard)


def console_main() -> int:
    """The console script's body: like :func:`main`, but the handlers stay for the exit.

    After the results are in place the handlers only record signals, so that nothing can
    interrupt the process between its last decision and its exit; the launcher then ends the
    process at once (``os._exit``) with the returned status.
    """
    from ._interrupts import InterruptGuard

    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
    guard = InterruptGuard().__enter__()
    status = _run(None, guard)
    guard.finish()
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
