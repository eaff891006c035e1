"""``nhms active``: its parser and its command, a thin layer over
:func:`nhms_env.experiments.active.run_active` (argparse only at import, so ``nhms --help``
stays light)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

__all__ = ["add_parser", "command"]


def _number(kind: type, test: Callable[[Any], bool], what: str) -> Callable[[str], Any]:
    def conv(s: str) -> Any:
        try:
            v = kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {s!r}") from None
        if not test(v):
            raise argparse.ArgumentTypeError(f"must be {what}, got {s!r}")
        return v

    return conv


def _onset(s: str) -> tuple[float, float]:
    lo, sep, hi = s.partition(":")
    try:
        a, b = float(lo), float(hi if sep else lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be LO:HI in s, got {s!r}") from None
    if not (math.isfinite(a) and math.isfinite(b) and 0 <= a <= b):
        raise argparse.ArgumentTypeError(f"must be LO:HI with 0 <= LO <= HI (s), got {s!r}")
    return a, b


def add_parser(
    sub: Any,
    add_out: Callable[[argparse.ArgumentParser], None],
    add_run: Callable[[argparse.ArgumentParser, int, str, str], None],
) -> None:
    """Add the ``active`` subcommand to ``sub`` (``add_out``: the CLI's --out/--force/--quiet;
    ``add_run``: its --workers, --chunk-size, --scheduler, --scheduler-timeout, --resume)."""
    p = sub.add_parser(
        "active",
        help="compare active-diagnosis policies at equal perturbation energy",
        description="Run perturbation policies on the same stratified episodes of "
        "NHMSActiveDiagnosis-v0 within one energy budget; accuracy with intervals, McNemar "
        "pairs, confusion and reliability tables, figures (CSV, Parquet, PNG, README.md).",
    )
    add_out(p)
    p.add_argument(
        "--policies",
        required=True,
        metavar="SPEC[,SPEC...]",
        help="comma-separated policies, each once: passive, random, sinusoid, prbs, pulsed, "
        "designed, adaptive, package.module:Class, an nhms.policies entry point, or sb3:PATH.zip",
    )
    positive = _number(float, lambda v: math.isfinite(v) and v > 0, "a positive number")
    count = _number(int, lambda v: v >= 1, "a positive integer")
    p.add_argument(
        "--energy",
        required=True,
        type=positive,  # the env refuses a zero budget: say so as the flag, before any work
        metavar="E",
        help="energy budget: mean 0.5 ||a||^2 of the normalised action per step (e.g. 0.006)",
    )
    p.add_argument("--episodes-per-class", type=count, default=30, metavar="N", help="default 30")
    p.add_argument(
        "--plant-uncertainty",
        default=None,
        metavar="NAME=SD,...",
        help="draw each episode's true plant with these relative sds, e.g. "
        "cL=0.1,flow_gain=0.05,beta=0.1,pressure_std=0.2 (default: the nominal plant)",
    )
    p.add_argument(
        "--onset",
        type=_onset,
        default=(0.0, 0.5),
        metavar="LO:HI",
        help="s (default 0:0.5); a policy factory with a latest_onset parameter gets HI",
    )
    p.add_argument(
        "--magnitude-scale", type=positive, default=1.0, metavar="S", help="fault sizes x S"
    )
    p.add_argument("--seed", type=_number(int, lambda v: v >= 0, "an integer >= 0"), default=0)
    add_run(p, 64, "episodes", "finish a run whose workers were lost")


def command(
    a: argparse.Namespace, run: Callable[[Callable[..., Any], Any, argparse.Namespace], int]
) -> int:
    """Run ``nhms active``: ``run(run_active, config, a)`` runs it with the run options of
    ``a`` and reports (``nhms_env.cli._run_and_report``)."""
    from .experiments.active import ActiveConfig, run_active

    specs = [s.strip() for s in a.policies.split(",")]
    if not all(specs):
        raise ValueError(f"--policies: give comma-separated specs, got {a.policies!r}")
    cfg = ActiveConfig(
        specs,
        a.energy,
        episodes_per_class=a.episodes_per_class,
        plant_uncertainty=a.plant_uncertainty,
        onset=a.onset,
        magnitude_scale=a.magnitude_scale,
        seed=a.seed,
        chunk_size=a.chunk_size,
    )
    return run(run_active, cfg, a)
