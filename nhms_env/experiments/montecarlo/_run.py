"""``run_benchmark``: check everything, run the chunks where asked, keep what finished."""

from __future__ import annotations

import os
import pickle
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..._validate import finite_positive, number, positive_integer
from . import _checkpoint
from ._backends import BenchmarkIncompleteError, ExecutionLost, execute_kept
from ._chunk import run_chunk
from ._config import BenchmarkConfig, tasks
from ._equal_arl import calibrate_detectors, with_calibrated_grids
from ._equal_table import equal_arl_result
from ._plants import plants_frame
from ._resolve import resolve_all
from ._result import BenchmarkResult
from ._scheduler import CONNECT_TIMEOUT
from ._specs import DetectorSpec
from ._tables import build_tables

__all__ = ["BenchmarkIncompleteError", "run_benchmark"]


def check_run_args(
    config: Any, kind: type, out: Any, force: bool, workers: Any, scheduler_timeout: Any
) -> tuple[int, float]:
    """The checks a run (``run_benchmark``, ``run_active``) makes before any work: a
    ``config`` of type ``kind``, a usable ``out``; returns (local processes, timeout s)."""
    from .._output import check_output_dir

    if not isinstance(config, kind):
        article = "an" if kind.__name__[0] in "AEIOU" else "a"
        raise ValueError(f"config must be {article} {kind.__name__}, got {config!r}")
    if out is not None:
        check_output_dir(out, force)
    nw = (os.cpu_count() or 1) if workers is None else positive_integer("workers", workers)
    timeout = number(
        "scheduler_timeout", scheduler_timeout, "a positive number of seconds", finite_positive
    )
    return nw, timeout


def by_reference(factory: Any) -> Any:
    """``factory`` if it pickles (workers get it by reference), else None (they resolve the
    spec themselves: a class defined in ``__main__`` or a closure does not pickle)."""
    try:
        pickle.dumps(factory)
    except Exception:
        return None
    return factory


def refuse_unresumed(ckpt: Path | None, held: str) -> None:
    """A checkpoint at ``ckpt`` (holding ``held``) is not run over without ``--resume``."""
    if ckpt is not None and ckpt.exists():
        raise ValueError(
            f"checkpoint {str(ckpt)!r} holds {held}: "
            "add --resume to finish it, or delete it to start afresh"
        )


def write_out(res: Any, out: Any, force: bool, ckpt: Path | None, resume: bool) -> None:
    """``res`` written into ``out`` (when given); the checkpoint a resumed run read goes only
    once ``out`` is in place (at the command line's commit)."""
    from .._output import output_dir, swap

    if out is not None:
        consumed = (ckpt,) if resume and ckpt is not None else ()
        with output_dir(out, force, consumes=consumed) as tmp:
            res.write(tmp)
    elif resume and ckpt is not None:
        swap(ckpt)  # removed, whole or gone at every moment


def _with_factories(cfg: BenchmarkConfig, parallel: bool) -> BenchmarkConfig:
    """``cfg`` with every registry spec replaced by the factory resolved here.

    Workers then build exactly the detectors checked here, including names registered
    at run time in this process (which a fresh worker process would not know).
    """
    from detectors import resolve_detector

    def fix(spec: DetectorSpec) -> DetectorSpec:
        factory = resolve_detector(spec.detector) if isinstance(spec.detector, str) else None
        inp = None if spec.input is None else fix(spec.input)
        if parallel and factory is not None:
            factory = by_reference(factory)
        return replace(spec, detector=factory or spec.detector, input=inp)

    return replace(cfg, detectors=tuple(fix(s) for s in cfg.specs))


def _checkpoint_dir(out: Any, checkpoint: Any) -> Path | None:
    if checkpoint is False:
        return None
    if checkpoint is None or checkpoint is True:
        return None if out is None else _checkpoint.checkpoint_path(out)
    if not isinstance(checkpoint, str | os.PathLike) or not os.fspath(checkpoint):
        raise ValueError(f"checkpoint must be a directory path, None or False, got {checkpoint!r}")
    return Path(os.path.abspath(Path(os.fspath(checkpoint)).expanduser()))


def _prior(
    cfg: BenchmarkConfig, ckpt: Path | None, resume: bool, whole_only: bool = False
) -> list[dict[str, Any]]:
    """The chunks to resume from (every refusal before any work, naming the checkpoint)."""
    if resume:
        if ckpt is None:
            raise ValueError("resume needs a checkpoint: give out (or checkpoint)")
        if whole_only:  # before calibrating: the configuration as given must match too
            data, _ = _checkpoint.check(ckpt, _checkpoint.FORMAT)
            if data.get("given") != _checkpoint.fingerprint(cfg):
                _checkpoint.load(ckpt, cfg)  # raises, naming what differs
            return []
        return _checkpoint.load(ckpt, cfg)
    refuse_unresumed(ckpt, "the finished runs of an incomplete benchmark")
    return []


def run_benchmark(
    config: BenchmarkConfig,
    *,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    checkpoint: str | os.PathLike[str] | bool | None = None,
    resume: bool = False,
    scheduler_timeout: float = CONNECT_TIMEOUT,
) -> BenchmarkResult:
    """Run the benchmark locally (process pool; ``workers=1`` in-process) or on Dask.

    Parameters
    ----------
    config : BenchmarkConfig
    out : path, optional
        Output directory for CSV, Parquet and PNG (checked before any run; written only
        when every run has finished).
    force : bool
        Replace existing results in ``out``.
    workers : int, optional
        Local processes (default ``os.cpu_count()``); ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``).
    progress : bool
        tqdm progress bar on stderr.
    checkpoint : path, bool or None
        Where finished chunks are kept if the workers or the cluster are lost. Default
        (None or True): ``OUT.checkpoint`` beside ``out`` (nowhere without ``out``);
        False: nowhere.
    resume : bool
        Load the finished chunks from the checkpoint, run only the missing ones, and
        delete the checkpoint once ``out`` is written.
    scheduler_timeout : float
        Seconds to wait for the scheduler to answer.

    Raises
    ------
    ValueError
        For bad arguments, an unusable ``out``, a detector that cannot be built (or, with
        ``config.arl0_s``, calibrated), or a checkpoint that does not match ``config``.
    ConnectionError
        If the scheduler does not answer as a Dask scheduler within ``scheduler_timeout``.
    BenchmarkIncompleteError
        If the workers or the cluster were lost; the finished chunks are in its
        ``checkpoint`` (rerun with ``resume=True``).
    KeyboardInterrupt
        At once on Ctrl-C (workers stopped, nothing written).
    """
    from .._output import check_name

    nw, timeout = check_run_args(config, BenchmarkConfig, out, force, workers, scheduler_timeout)
    ckpt = _checkpoint_dir(out, checkpoint)
    if ckpt is not None:
        check_name(ckpt, f"checkpoint {str(ckpt)!r} (kept if the workers are lost)")
    resolve_all(config.specs)
    parallel = scheduler is not None or nw > 1
    t0 = time.perf_counter()
    calibrations, given = None, config
    if config.arl0_s is not None:
        _prior(config, ckpt, bool(resume), whole_only=True)  # refused before calibrating
        try:
            calibrations = calibrate_detectors(
                _with_factories(config, parallel),
                workers=nw,
                scheduler=scheduler,
                scheduler_timeout=timeout,
                progress=progress,
            )
        except ExecutionLost as lost:
            raise BenchmarkIncompleteError(
                f"{lost.reason} while calibrating the detectors to --arl0 (before any run; "
                "nothing was kept)",
                0,
                len(tasks(config)),
                None,
            ) from None
        config = with_calibrated_grids(config, calibrations)
    calibration_s = time.perf_counter() - t0
    done = _prior(config, ckpt, bool(resume))
    have = {(c["scenario"], c["lo"]) for c in done}
    run_cfg = _with_factories(config, parallel)
    todo = [(run_cfg, j, lo, hi) for _, j, lo, hi in tasks(config) if (j, lo) not in have]
    new = execute_kept(
        run_chunk,
        todo,
        done,
        units=config.runs * len(config.scenarios),
        desc="benchmark",
        unit="run",
        workers=nw,
        scheduler=scheduler,
        timeout=timeout,
        progress=progress,
        ckpt=ckpt,
        save=lambda path, finished: _checkpoint.save(path, config, finished, given),
    )
    elapsed = time.perf_counter() - t0
    chunks = done + new
    runs, roc, summary, arl = build_tables(config, chunks)
    equal = (
        None if calibrations is None else equal_arl_result(config, roc, calibrations, calibration_s)
    )
    res = BenchmarkResult(
        runs, roc, summary, arl, config, elapsed, plants_frame(config, chunks), equal
    )
    write_out(res, out, force, ckpt, bool(resume))
    return res
