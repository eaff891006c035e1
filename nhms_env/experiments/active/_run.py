""":func:`run_active`: check everything, run the chunks where asked, keep what finished."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from ..montecarlo import CONNECT_TIMEOUT
from ..montecarlo._backends import execute_kept
from ..montecarlo._run import by_reference, check_run_args, refuse_unresumed, write_out
from . import _checkpoint
from ._chunk import build, run_chunk
from ._config import ActiveConfig, tasks
from ._result import ActiveResult
from ._tables import (
    confusion_frame,
    episodes_frame,
    mcnemar_frame,
    policies_frame,
    reliability_frame,
)

__all__ = ["run_active"]


def _factories(cfg: ActiveConfig, parallel: bool) -> list[Any]:
    """Every policy resolved and built here once (a bad spec fails before any run); the
    factories the tasks carry (None where a worker must resolve the spec itself)."""
    from ...envs.policy_registry import resolve_policy

    out: list[Any] = []
    for j, spec in enumerate(cfg.policies):
        factory: Any = resolve_policy(spec)
        build(cfg, j, factory)
        if parallel:
            factory = by_reference(factory)
        out.append(factory)
    return out


def _prior(cfg: ActiveConfig, ckpt: Path | None, resume: bool, expected: set) -> list[dict]:
    if resume:
        if ckpt is None:
            raise ValueError("resume needs a checkpoint: give out")
        return _checkpoint.load(ckpt, cfg, expected)
    refuse_unresumed(ckpt, "the finished episodes of an incomplete comparison")
    return []


def run_active(
    config: ActiveConfig,
    *,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    resume: bool = False,
    scheduler_timeout: float = CONNECT_TIMEOUT,
) -> ActiveResult:
    """Run every policy of ``config`` on the same episodes, locally or on Dask.

    Parameters
    ----------
    config : ActiveConfig
    out : path, optional
        Output directory (checked before any run; written only when every episode has
        finished, never half).
    force : bool
        Replace earlier results nhms wrote in ``out``.
    workers : int, optional
        Local processes (default ``os.cpu_count()``; 1: in this process); ignored with
        ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``).
    progress : bool
        tqdm progress bar on stderr.
    resume : bool
        Load the chunks kept in ``OUT.checkpoint`` by a run whose workers were lost, run only
        the missing ones, and delete the checkpoint once ``out`` is written.
    scheduler_timeout : float
        Seconds to wait for the scheduler to answer.

    Raises
    ------
    ValueError
        For a bad argument or spec, an unusable ``out``, a checkpoint of another comparison,
        or a policy that raises or returns anything but two finite numbers
        (:class:`~nhms_env.envs.PolicyError`).
    ConnectionError
        If the scheduler does not answer within ``scheduler_timeout``.
    BenchmarkIncompleteError
        If the workers or the cluster were lost; the finished chunks are kept for ``resume``.
    """
    nw, t = check_run_args(config, ActiveConfig, out, force, workers, scheduler_timeout)
    t0 = time.perf_counter()
    factories = _factories(config, scheduler is not None or nw > 1)
    seeds = config.episode_seeds()
    all_tasks = tasks(config, len(seeds))
    ckpt = None if out is None else _checkpoint.checkpoint_path(out)
    done = _prior(config, ckpt, bool(resume), set(all_tasks))
    have = {(c["policy"], c["lo"]) for c in done}
    todo = [
        (config, j, lo, hi, factories[j], seeds[lo:hi])
        for j, lo, hi in all_tasks
        if (j, lo) not in have
    ]
    total = len(all_tasks)
    new = execute_kept(
        run_chunk,
        todo,
        done,
        units=sum(len(task[5]) for task in todo) + sum(c["hi"] - c["lo"] for c in done),
        desc="active",
        unit="episode",
        workers=nw,
        scheduler=scheduler,
        timeout=t,
        progress=progress,
        ckpt=ckpt,
        save=lambda path, finished: _checkpoint.save(path, config, finished, total),
    )
    episodes = episodes_frame(config, done + new)
    res = ActiveResult(
        config,
        episodes,
        policies_frame(episodes),
        mcnemar_frame(episodes),
        confusion_frame(episodes),
        reliability_frame(episodes),
        time.perf_counter() - t0,
    )
    write_out(res, out, force, ckpt, bool(resume))
    return res
