"""The ``nhms`` command line: reproduce, simulate, validate, detect, benchmark, active.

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
:func:`console_main` (from ``_nhms_launcher``, whose interrupt guard is in place before the
imports).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = ["build_parser", "console_main", "main"]
from ._cli_parser import build_parser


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
    from .experiments._output import check_output_dir, output_dir

    check_output_dir(a.out, a.force)  # before the heavy imports: a refused --out costs ~0.1 s
    import numpy as np

    from . import NHMSParameters, SensorNoise, simulate
    from .experiments.recordings import write_recording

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
    from .experiments._output import check_output_dir
    from .experiments._recording_args import parse_column_map

    # validate_recording's first checks, before its heavy imports: a refusal costs ~0.1 s
    columns = parse_column_map(a.columns)
    check_output_dir(a.out, a.force, inputs=[a.file])
    from .experiments.recordings import validate_recording

    res = validate_recording(
        a.file,
        a.out,
        column=a.column,
        fs=a.fs,
        columns=columns,
        force=a.force,
        alpha=a.alpha,
    )
    _print(res.summary())
    return 0


def _cmd_detect(a: argparse.Namespace) -> int:
    from .experiments._output import check_output_dir
    from .experiments._recording_args import check_calibration_request, parse_column_map

    # detect_recording's first checks, before its heavy imports: a refusal costs ~0.1 s
    columns = parse_column_map(a.columns)
    check_output_dir(a.out, a.force, inputs=[a.file])
    check_calibration_request(a.calibrate, a.arl0, a.calibrate_for, a.threshold, a.h1)
    from .experiments.recordings import detect_recording

    res = detect_recording(
        a.file,
        a.out,
        columns=columns,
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


def _run_options(a: argparse.Namespace) -> dict[str, Any]:
    """The runner's keywords from ``--out``, ``--force``, ``--quiet`` and the run options of
    ``benchmark`` and ``active`` (``_cli_parser._add_run``). With ``--scheduler``, Dask's
    loggers are silenced first: a lost cluster is reported in one line, where the client
    would log a traceback for every failed reconnection (distributed sets levels per logger).
    """
    if a.scheduler is not None:
        import logging

        import distributed  # noqa: F401  (configures its loggers, which are then silenced)

        for name in list(logging.root.manager.loggerDict):
            if name.split(".")[0] == "distributed":
                logging.getLogger(name).setLevel(logging.CRITICAL)
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
    return {
        "out": a.out,
        "force": a.force,
        "workers": a.workers,
        "scheduler": a.scheduler,
        "scheduler_timeout": a.scheduler_timeout,
        "resume": a.resume,
        "progress": not a.quiet,
    }


def _run_and_report(run: Callable[..., Any], cfg: Any, a: argparse.Namespace) -> int:
    """``run(cfg)`` (``run_benchmark``, ``run_active``) with :func:`_run_options`; print its
    summary and where it wrote."""
    res = run(cfg, **_run_options(a))
    _print(res.summary())
    _print(f"wrote {Path(a.out)} in {res.elapsed:.1f} s")
    return 0


def _cmd_benchmark(a: argparse.Namespace) -> int:
    # the checks that need no simulator, before its imports (numba, pandas: ~1 s)
    if a.arl0_samples is not None and a.arl0 is None:
        raise ValueError("--arl0-samples applies to the equal-ARL comparison: give --arl0 too")
    plant_uncertainty = _plant_uncertainty(a.plant_uncertainty, a.plant_offset)
    from .experiments.montecarlo import BenchmarkConfig, run_benchmark

    cfg = BenchmarkConfig.from_names(
        runs=a.runs,
        seed=a.seed,
        scenarios=a.scenarios,
        detectors=a.detectors,
        valve=a.valve,
        chunk_size=a.chunk_size,
        plant_uncertainty=plant_uncertainty,
        in_control_from=a.in_control_from,
        arl0_s=a.arl0,
        **({} if a.arl0_samples is None else {"arl0_max_samples": a.arl0_samples}),
    )
    return _run_and_report(run_benchmark, cfg, a)


def _cmd_active(a: argparse.Namespace) -> int:
    from ._cli_active import command

    return command(a, _run_and_report)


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
    import signal

    prefix = f"nhms {command}" if command else "nhms"
    if os.environ.get("NHMS_DEBUG") and not isinstance(exc, KeyboardInterrupt):
        with contextlib.suppress(Exception):
            traceback.print_exception(exc, file=sys.stderr)
    received = getattr(guard, "received", None)
    # A signal that arrived is why the run ended, whatever exception came out of it: an
    # extension module interrupted inside its initialisation reports ImportError, not
    # KeyboardInterrupt (numpy and numba load lazily, inside the command).
    if isinstance(exc, KeyboardInterrupt) or isinstance(received, int):
        signum = received or signal.SIGINT  # the guard records the signal it raises
        left = "; --out was left as it was" if command else ""
        _say(f"{prefix}: interrupted by {signal.Signals(signum).name}{left}")
        return 128 + signum
    # SimulationError can only have been raised if its module was loaded; importing it here
    # would load numba (~0.5 s) into every refused command line
    user_errors: tuple[type[BaseException], ...] = (ValueError, OSError)
    runner = sys.modules.get(f"{__package__}._runner")
    if runner is not None:
        user_errors += (runner.SimulationError,)
    if isinstance(exc, user_errors):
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
    from _nhms_launcher import deferred, raise_if_received

    from .experiments._output import staged_outputs

    raise_if_received()  # a signal the guard recorded during the imports, or one swallowed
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
    from _nhms_launcher import InterruptGuard

    if threading.current_thread() is not threading.main_thread():
        return _run(argv, None)
    with InterruptGuard() as guard:
        return _run(argv, guard)


def console_main(guard: Any) -> int:
    """The console script's body: like :func:`main`, under the launcher's ``guard``, which
    stays for the exit.

    After the results are in place the guard only records signals, so that nothing can
    interrupt the process between its last decision and its exit; the launcher then ends the
    process at once (``os._exit``) with the returned status.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
    status = _run(None, guard)
    guard.finish()
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
