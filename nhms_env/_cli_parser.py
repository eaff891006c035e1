"""The argument parser of ``nhms``: the argument types (one-line errors, exit status 2) and every
subcommand's options; :mod:`nhms_env.cli` runs the commands. Imports argparse only, so that
``nhms --help`` stays light."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from typing import Any

__all__ = ["build_parser"]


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


def _add_run(p: argparse.ArgumentParser, chunk_size: int, unit: str, resume: str) -> None:
    """The options of a command run on local processes or a Dask cluster (``benchmark``,
    ``active``), which ``nhms_env.cli._run_options`` hands to its runner."""
    p.add_argument(
        "--workers", type=_positive(int), default=None, help="local processes (default: CPU count)"
    )
    p.add_argument("--chunk-size", type=_positive(int), default=chunk_size, help=f"{unit} per task")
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
    p.add_argument("--resume", action="store_true", help=resume)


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
        "fixed_threshold_glrt, adaptive_glrt (aliases glrt_fixed, glrt_adaptive), cusum, "
        "glr_cusum, ewma, variance_cusum, or any registry "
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
    _add_run(
        p,
        25,
        "runs",
        "finish a benchmark whose workers or cluster were lost: load the finished runs kept "
        "in OUT.checkpoint, compute only the missing ones",
    )
    from ._cli_active import add_parser

    add_parser(sub, _add_out, _add_run)
    return parser
