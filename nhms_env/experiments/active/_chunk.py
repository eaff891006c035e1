"""One task of a policy comparison: one policy over a slice of the paired episodes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ._config import ActiveConfig

__all__ = ["EPISODE_ARRAYS", "build", "run_chunk"]

#: The per-episode arrays a chunk returns (the fields of :class:`~nhms_env.envs.EpisodeBatch`).
EPISODE_ARRAYS = (
    "seeds",
    "truth",
    "decision",
    "belief",
    "detection_step",
    "isolation_step",
    "isolated",
    "onset_step",
    "energy",
    "returns",
)


def build(cfg: ActiveConfig, j: int, factory: Callable[..., Any] | None) -> Any:
    """Policy ``j`` of ``cfg`` at its energy (``factory``: resolved by the caller, or None).

    A factory with a parameter named ``latest_onset`` is told the end of ``cfg.onset``, s
    (the built-in ``adaptive`` waits for it)."""
    import inspect

    from ...envs.policy_registry import build_policy, resolve_policy

    spec = cfg.policies[j]
    factory = factory or resolve_policy(spec)
    try:
        takes_onset = "latest_onset" in inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a callable without a signature
        takes_onset = False
    params = {"latest_onset": cfg.onset[1]} if takes_onset else {}
    return build_policy(spec, factory, cfg.energy, **params)


def run_chunk(task: tuple[ActiveConfig, int, int, int, Any, list[int]]) -> dict[str, Any]:
    """Run policy ``j`` on ``seeds`` (episodes ``lo:hi``); plain arrays, picklable."""
    from ...envs import run_episodes

    cfg, j, lo, hi, factory, seeds = task
    policy = build(cfg, j, factory)
    kw = cfg.env_kwargs(normalize_obs=bool(getattr(policy, "normalize_obs", False)))
    r = run_episodes(kw, policy, seeds, energy_budget=cfg.energy, name=cfg.policies[j])
    out: dict[str, Any] = {"policy": j, "lo": lo, "hi": hi}
    out.update({k: np.asarray(getattr(r, k)) for k in EPISODE_ARRAYS})
    return out
