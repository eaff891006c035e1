"""Run tasks in this process, in local worker processes, or on a Dask cluster.

All three return the results of every task, or raise:

* ``KeyboardInterrupt`` at once (within about one task in this process): queued tasks are
  cancelled and local workers are terminated, not waited for;
* :class:`ExecutionLost` when the workers or the cluster went away (a worker process killed,
  the scheduler lost, no worker left for :data:`NO_WORKER_TIMEOUT` s); it carries the
  results that had finished, so the caller can keep them;
* the task's own exception when a task fails.

The task function must be picklable by reference (a module-level function).
:func:`execute_kept` wraps :func:`execute` for the benchmark and the policy comparison: a
progress bar, and on a lost cluster the finished chunks saved for ``resume`` and
:class:`BenchmarkIncompleteError` raised.
"""

from __future__ import annotations

import contextlib
import gc
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "NO_WORKER_TIMEOUT",
    "BenchmarkIncompleteError",
    "ExecutionLost",
    "execute",
    "execute_kept",
]

#: Seconds a Dask run may go without a single worker before it counts as lost.
NO_WORKER_TIMEOUT = 60.0
_POLL = 1.0
_TICK = 0.05


class ExecutionLost(Exception):
    """The workers went away; ``results`` holds what had finished."""

    def __init__(self, reason: str, results: list[Any]) -> None:
        super().__init__(reason)
        self.reason = reason
        self.results = results


class BenchmarkIncompleteError(OSError):
    """The workers or the cluster were lost before every chunk had finished.

    Attributes
    ----------
    finished, total : int
        Chunks finished (checkpoint included) and chunks in all.
    checkpoint : pathlib.Path or None
        Where the finished chunks were saved (None if nowhere: no ``out`` or checkpoint).
    """

    def __init__(self, message: str, finished: int, total: int, checkpoint: Path | None) -> None:
        super().__init__(message)
        self.finished = finished
        self.total = total
        self.checkpoint = checkpoint

    def __str__(self) -> str:
        return str(self.args[0])


def execute_kept(
    fn: Callable[[Any], dict[str, Any]],
    todo: Sequence[Any],
    done: list[dict[str, Any]],
    *,
    units: int,
    desc: str,
    unit: str,
    workers: int,
    scheduler: str | None,
    timeout: float,
    progress: bool,
    ckpt: Path | None,
    save: Callable[[Path, list[dict[str, Any]]], None],
) -> list[dict[str, Any]]:
    """The results of ``todo`` (chunks ``{"lo", "hi", ...}``) with a progress bar over
    ``units`` (``unit`` each; those of ``done`` already counted).

    If the workers are lost, ``save(ckpt, finished)`` keeps the finished chunks (``done``
    and the new ones; only when there is a checkpoint ``ckpt`` and anything new finished), and
    :class:`BenchmarkIncompleteError` says where they are and how to resume.
    """
    from tqdm.auto import tqdm

    total = len(todo) + len(done)
    bars: list[Any] = []

    def start() -> None:
        initial = sum(c["hi"] - c["lo"] for c in done)
        bars.append(tqdm(total=units, initial=initial, desc=desc, unit=unit, disable=not progress))

    try:
        return execute(
            fn,
            todo,
            workers=workers,
            scheduler=scheduler,
            scheduler_timeout=timeout,
            progress=lambda r: bars[0].update(r["hi"] - r["lo"]),
            started=start,
        )
    except ExecutionLost as lost:
        finished = done + lost.results
        kept = ""
        if ckpt is not None and lost.results:
            save(ckpt, finished)
            kept = (
                f"; the finished {unit}s are kept in {str(ckpt)!r}: run the same command "
                "with --resume to compute only the missing ones"
            )
        elif ckpt is not None and done:
            kept = f"; {str(ckpt)!r} still holds the earlier finished {unit}s (use --resume)"
        raise BenchmarkIncompleteError(
            f"{lost.reason} after {len(finished)} of {total} chunks{kept}",
            len(finished),
            total,
            ckpt if (ckpt is not None and finished) else None,
        ) from None
    finally:
        for bar in bars:
            bar.close()


def _ignore_sigint() -> None:
    # A terminal's Ctrl-C reaches the whole process group; the parent alone decides, and
    # terminates the workers, so they print no tracebacks of their own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT while worker processes are started (they inherit the mask).

    A worker then never sees a terminal's Ctrl-C, not even while it is still importing
    (before its initializer runs); in the parent the signal is only delayed until the
    block ends, never lost.
    """
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:  # pragma: no cover - not POSIX
        yield
        return
    old = mask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)


def execute(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    *,
    workers: int,
    scheduler: str | None = None,
    scheduler_timeout: float = 10.0,
    progress: Callable[[Any], None] | None = None,
    started: Callable[[], None] | None = None,
) -> list[Any]:
    """``[fn(t) for t in tasks]`` in completion order (see the module docstring).

    ``started`` is called once the back-end is ready (the scheduler answered), and
    ``progress`` with each result as it arrives.
    """
    report = progress or (lambda r: None)
    ready = started or (lambda: None)
    if not tasks:
        return []
    if scheduler is not None:
        from ._scheduler import connect_client

        client = connect_client(scheduler, scheduler_timeout)
        ready()
        return _run_on(client, fn, tasks, scheduler_timeout, report)
    ready()
    if workers == 1:
        out = []
        for t in tasks:
            out.append(fn(t))
            report(out[-1])
        return out
    return _processes(fn, tasks, workers, report)


def _terminate(ex: Any) -> None:
    """Cancel what is queued and stop the worker processes now (no waiting for tasks)."""
    kill = getattr(ex, "terminate_workers", None)  # Python >= 3.14
    if callable(kill):
        kill()
        return
    # Before 3.14 the executor offers no way to stop a running task but its process table,
    # which shutdown() clears: take it first.
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout=5.0)
    # With the workers gone nothing reads the task queue: its feeder thread must not wait to
    # flush it. Waiting for the manager thread then lets the queues (and their named
    # semaphores) be freed before the CLI's os._exit, instead of being reported as leaked
    # by multiprocessing's resource tracker; but a bounded wait, since a worker terminated
    # while it held a queue's lock can leave that thread waiting for ever (a Ctrl-C once
    # hung a benchmark this way).
    queue = getattr(ex, "_call_queue", None)
    if queue is not None:
        queue.cancel_join_thread()
    manager = getattr(ex, "_executor_manager_thread", None)
    ex.shutdown(wait=False, cancel_futures=True)
    if manager is not None:
        manager.join(timeout=5.0)


def _processes(
    fn: Callable[[Any], Any], tasks: Sequence[Any], workers: int, report: Callable[[Any], None]
) -> list[Any]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # spawn: numba's thread pool is not fork-safe once the parent has used it.
    ex = ProcessPoolExecutor(
        min(workers, len(tasks)), mp_context=mp.get_context("spawn"), initializer=_ignore_sigint
    )
    out: list[Any] = []
    try:
        # Python < 3.14 starts spawned workers on demand, inside submit().
        with _sigint_blocked():
            futs = [ex.submit(fn, t) for t in tasks]
        for f in as_completed(futs):
            try:
                r = f.result()
            except BrokenProcessPool as exc:
                raise ExecutionLost(f"a worker process died ({exc})", out) from None
            out.append(r)
            report(r)
    except BaseException:
        _terminate(ex)
        # Free the pool's queues now (they hold named semaphores): the CLI ends with
        # os._exit, and semaphores still registered then are reported as leaked.
        del ex
        gc.collect()
        raise
    ex.shutdown(wait=True)
    return out


def _run_on(
    client: Any,
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    timeout: float,
    report: Callable[[Any], None],
) -> list[Any]:
    futs: list[Any] = []
    try:
        futs = client.map(fn, list(tasks), pure=False)
        return _gather(client, futs, report)
    except BaseException:
        if futs and client.status == "running":
            try:
                client.cancel(futs)
            except Exception:  # the cluster may be gone already; nothing left to cancel
                pass
        raise
    finally:
        try:
            client.close(timeout=timeout)
        except Exception:  # closing a client whose scheduler died may fail; it is closed
            pass


def _gather(client: Any, futs: list[Any], report: Callable[[Any], None]) -> list[Any]:
    from distributed import as_completed

    out: list[Any] = []
    done = as_completed(futs, loop=client.loop)
    no_workers_since: float | None = None
    last_check = time.monotonic()
    while not done.is_empty():
        batch = done.next_batch(block=False)
        for f in batch:
            out.append(_result(f, out))
            report(out[-1])
        if batch:
            continue
        time.sleep(_TICK)
        if time.monotonic() - last_check > _POLL:
            no_workers_since = _check_workers(client, out, no_workers_since)
            last_check = time.monotonic()
    return out


def _result(f: Any, out: list[Any]) -> Any:
    """A finished future's result; ExecutionLost if it was lost with the cluster."""
    from distributed import KilledWorker

    if f.status == "error":
        err = f.exception()
        if isinstance(err, KilledWorker):
            raise ExecutionLost(f"the Dask cluster was lost (workers died: {err})", out) from None
        return f.result()  # re-raises the task's own exception
    if f.status != "finished":
        raise ExecutionLost(f"the Dask cluster was lost (a task was {f.status})", out)
    try:
        return f.result()
    except Exception as exc:  # the scheduler went away while the result was fetched
        raise ExecutionLost(_lost_reason(exc), out) from None


def lost_cluster(client: Any, exc: BaseException, out: list[Any]) -> ExecutionLost | None:
    """``ExecutionLost`` if ``exc``, raised by work on ``client``'s cluster, came from losing
    the cluster (the client is closed, the scheduler does not answer or has no worker, or
    ``exc`` is a lost-worker error); None if the cluster is up (``exc`` is the work's own)."""
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        return ExecutionLost(f"the Dask cluster was lost (workers died: {exc})", out)
    try:
        up = client.status == "running" and len(client.nthreads()) > 0
    except Exception:  # any failure to reach the scheduler means it is gone
        up = False
    return None if up else ExecutionLost(_lost_reason(exc), out)


def _lost_reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"the Dask cluster was lost ({type(exc).__name__}: {text[:200]})"


def _check_workers(client: Any, out: list[Any], since: float | None) -> float | None:
    if client.status != "running":
        raise ExecutionLost(f"the Dask cluster was lost (the client is {client.status})", out)
    try:
        n = len(client.nthreads())
    except Exception as exc:  # any failure to reach the scheduler means it is gone
        raise ExecutionLost(_lost_reason(exc), out) from None
    if n:
        return None
    now = time.monotonic()
    if since is None:
        return now
    if now - since > NO_WORKER_TIMEOUT:
        raise ExecutionLost(f"the Dask cluster has had no worker for {NO_WORKER_TIMEOUT:g} s", out)
    return since
