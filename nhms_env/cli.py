"""The ``nhms`` command line: reproduce, simulate, validate, detect, benchmark.

Each subcommand is a thin layer over a function of :mod:`nhms_env.experiments`. User errors
(bad arguments, malformed files, an existing output directory without ``--force``) end with a
one-line message on stderr and exit status 2; results are written atomically to ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse prints the usage too; keep the one-line contract.
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive(kind: type = float) -> Any:
    def conv(s: str) -> Any:
        try:
            v = kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a positive {kind.__name__}, got {s!r}"
            ) from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {s!r}")
        return v

    return conv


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
    p.add_argument("--valve", type=float, default=1.6e-3, help="valve opening, m")
    p.add_argument("--supply", type=_positive(), default=80.0, help="supply pressure, bar")
    p.add_argument("--base-leakage", type=float, default=0.19, help="plant c_L, cm^3/s/bar")
    p.add_argument(
        "--leak",
        action="append",
        default=[],
        metavar="START,SIZE[,END[,RAMP]]",
        help="leakage fault (s, cm^3/s/bar, s, s); repeatable",
    )
    p.add_argument("--pressure-std", type=float, default=0.0963, help="pressure noise, bar")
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
        help="rename file columns to the documented names",
    )
    p.add_argument("--alpha", type=float, default=0.05, help="significance level")
    _add_out(p)

    p = sub.add_parser(
        "detect",
        help="run the GLRT detectors on a recording",
        description="Compute the leakage residual of a recording and run the "
        "fixed-threshold (Eq. 40) and adaptive (Eq. 41) GLRT detectors.",
    )
    p.add_argument("file", metavar="FILE")
    p.add_argument("--columns", action="append", metavar="OLD=NEW")
    p.add_argument("--fs", type=_positive(), default=None, metavar="HZ")
    p.add_argument("--window", type=_positive(), default=1.2, help="Eq. (40) window, s")
    p.add_argument("--mode", choices=("sliding", "growing"), default="sliding")
    p.add_argument("--threshold", type=_positive(), default=100.0, help="fixed threshold")
    p.add_argument("--delta", type=_positive(), default=50.0)
    p.add_argument("--h", type=_positive(), default=90.0)
    p.add_argument("--gamma0", type=float, default=30.0)
    p.add_argument("--h1", type=_positive(), default=30.0)
    p.add_argument("--h2", type=float, default=None, help="default h1/2")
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
    p.add_argument("--valve", type=float, default=1.6e-3, help="valve opening, m")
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
    )
    res = r.results
    op = res["operating_point"]
    print(
        f"operating point x_v = {op['valve_opening_m'] * 1e3:g} mm ({op['eq40_reading']} "
        f"window), validity ratio {op['validity_ratio']:.3g}"
    )
    for k in (
        "glrt_max",
        "glrt_argmax_time",
        "fixed_threshold_delay",
        "adaptive_detection_delay",
        "adaptive_reversion_time",
        "experiment_detection_delay",
        "experiment_reversion_time",
        "false_alarms",
    ):
        v = res[k]
        shown = f"{v:.4g}" if isinstance(v, float) else str(v)
        print(f"  {k:28s} {shown:>10}   (paper {res['paper'][k]})")
    print(f"wrote {Path(a.out)}/REPORT.md in {r.elapsed:.1f} s")
    return 0


def _cmd_simulate(a: argparse.Namespace) -> int:
    import numpy as np

    from . import LeakageFault, NHMSParameters, SensorNoise, simulate
    from .experiments._output import check_output_dir, output_dir
    from .experiments.recordings import write_recording

    check_output_dir(a.out, a.force)
    faults = []
    for spec in a.leak:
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
    tr = simulate(
        a.duration,
        dt=a.dt,
        valve=a.valve,
        supply=a.supply,
        faults=faults,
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
    print(f"wrote {Path(a.out) / name} ({tr.t.size} samples)")
    return 0


def _validity_line(out: str) -> str:
    import json

    s = json.loads((Path(out) / "summary.json").read_text())
    if s.get("valid_fraction") is None:
        return "residual validity: not checked (values read from the file, not computed)"
    return (
        f"residual validity: {s['valid_fraction']:.1%} of samples valid, median validity ratio "
        f"sigma/(p - y2) = {s['median_validity_ratio']:.3g}"
    )


@contextlib.contextmanager
def _relay_low_validity(command: str) -> Iterator[None]:
    """Turn LowValidityWarning into one stderr line; other warnings pass through unchanged."""
    from .experiments.recordings import LowValidityWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        if issubclass(w.category, LowValidityWarning):
            msg = " ".join(str(w.message).split())
            print(f"nhms {command}: warning: {msg}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)


def _cmd_validate(a: argparse.Namespace) -> int:
    from .experiments.recordings import parse_column_map, validate_recording

    with _relay_low_validity("validate"):
        rep = validate_recording(
            a.file,
            a.out,
            column=a.column,
            fs=a.fs,
            columns=parse_column_map(a.columns),
            force=a.force,
            alpha=a.alpha,
        )
    print(rep.summary())
    print(_validity_line(a.out))
    return 0


def _cmd_detect(a: argparse.Namespace) -> int:
    from .experiments.recordings import detect_recording, parse_column_map

    with _relay_low_validity("detect"):
        table = detect_recording(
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
        )
    for name in ("fixed_alarm", "adaptive_alarm"):
        on = table["time"][table[name].to_numpy()]
        first = f"{on.iloc[0]:.3f} s" if len(on) else "never"
        print(f"{name:15s} first alarm: {first}; alarm on {len(on)} of {len(table)} samples")
    print(_validity_line(a.out))
    print(f"wrote {Path(a.out)}")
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
    cfg = BenchmarkConfig.from_names(
        runs=a.runs,
        seed=a.seed,
        scenarios=a.scenarios,
        detectors=a.detectors,
        valve=a.valve,
        chunk_size=a.chunk_size,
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
    print(res.summary_text())
    print(f"wrote {Path(a.out)} in {res.elapsed:.1f} s")
    return 0


_COMMANDS = {
    "reproduce": _cmd_reproduce,
    "simulate": _cmd_simulate,
    "validate": _cmd_validate,
    "detect": _cmd_detect,
    "benchmark": _cmd_benchmark,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``nhms``; returns the exit status (0 success, 2 user error)."""
    from .simulator import SimulationError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return int(exc.code or 0)
    try:
        return _COMMANDS[args.command](args)
    except (ValueError, FileNotFoundError, SimulationError, OSError) as exc:
        msg = " ".join(str(exc).split())
        print(f"nhms {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nhms {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
