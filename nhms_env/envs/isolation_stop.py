"""Calibrating the isolator's sequential stop: a bounded rate of wrong isolations, measured.

The isolator names a fault (``isolated``, ``isolation_step``) the first time, after a
detection, that one fault hypothesis holds a belief >= ``confidence`` for ``min_dwell``
consecutive samples. Were the belief an exact posterior, stopping at 0.95 would be wrong at
most 5 % of the time (optional stopping of a posterior martingale). The isolator's belief is
quasi-Bayesian (docs/envs.md, "The isolator"): its final beliefs are calibrated under the
benchmark's mismatch, but the belief *path* is not, so the first crossing of 0.95 is wrong
more often than 5 % (14-23 % under the full mismatch and a random onset,
benchmarks/results/active_diagnosis.md).

The stop rule does not feed back into the episode (the belief, the observation and the
reward do not depend on it), so one recorded run gives the first isolation of every
``(confidence, min_dwell)`` exactly: :func:`record_decisions` records, per sample, the most
probable hypothesis, its belief and the detection flag (:class:`DecisionTrace`), and
:func:`choose_stop_rule` picks, on training episodes, the rule that isolates the most
episodes correctly among those whose wrong-isolation rate has a one-sided Clopper-Pearson
upper bound <= ``alpha``. Check it on held-out episodes (:meth:`DecisionTrace.stop_table`):
the choice is made on the training data, so its own bound is optimistic by the selection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import positive_integer, real_number
from .evaluation import EpisodeBatch, _check_run_args, _concat, _run_chunk
from .policies import Policy

__all__ = [
    "DEFAULT_CONFIDENCES",
    "DEFAULT_DWELLS",
    "DecisionTrace",
    "StopRule",
    "choose_stop_rule",
    "record_decisions",
]

_MAX_CONFIDENCE = 1.0 - 1e-12  #: the isolator's own upper bound on ``confidence``
#: Candidate beliefs ``1 - alpha`` of the stop rule.
DEFAULT_CONFIDENCES = (0.95, 0.98, 0.99, 0.995, 0.998, 0.999, 0.9995, 0.9999)
#: Candidate dwells (consecutive samples at or above the confidence).
DEFAULT_DWELLS = (20, 50, 100, 200)

_STOP_COLUMNS = (
    "confidence",
    "min_dwell",
    "episodes",
    "isolations",
    "correct_isolations",
    "wrong_isolations",
    "wrong_rate",
    "wrong_upper",
    "delay_median_steps",
)


def _upper_bound(wrong: int, made: int, level: float) -> float:
    """One-sided Clopper-Pearson upper bound of a binomial proportion (1 when nothing made)."""
    from detectors import clopper_pearson

    return 1.0 if made == 0 else clopper_pearson(wrong, made, level, side="upper")[1]


@dataclass(frozen=True, eq=False)
class DecisionTrace:
    """Per-sample decisions of a batch of episodes (the input of :func:`choose_stop_rule`).

    Attributes
    ----------
    truth : ndarray of int, shape (episodes,)
        Index into :data:`HYPOTHESES` of the true scenario.
    onset_step : ndarray of int, shape (episodes,)
        True onset sample, -1 without a fault.
    decision : ndarray of int8, shape (episodes, samples)
        Most probable hypothesis after each sample (sample 0 is the reset's).
    top_belief : ndarray, shape (episodes, samples)
        Its belief.
    detected : ndarray of bool, shape (episodes, samples)
        Whether the isolator's detection had fired.
    episodes : EpisodeBatch or None
        The run's outcome (None for a trace built by hand).
    """

    truth: np.ndarray
    onset_step: np.ndarray
    decision: np.ndarray
    top_belief: np.ndarray
    detected: np.ndarray
    episodes: EpisodeBatch | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        kinds = {"truth": "iu", "onset_step": "iu", "decision": "iu", "top_belief": "fiu"}
        for name, allowed in kinds.items():
            arr = np.asarray(getattr(self, name))
            if arr.dtype.kind not in allowed:
                what = "integer" if allowed == "iu" else "real"
                raise ValueError(f"{name} must be an {what} array, got dtype {arr.dtype}")
            object.__setattr__(self, name, arr)
        detected = np.asarray(self.detected)
        if detected.dtype.kind != "b":
            raise ValueError(f"detected must be a boolean array, got dtype {detected.dtype}")
        object.__setattr__(self, "detected", detected)
        if np.ndim(self.truth) != 1 or np.shape(self.truth)[0] < 1:
            raise ValueError(
                f"truth must be a 1-D array of >= 1 hypothesis indices, got shape "
                f"{np.shape(self.truth)}"
            )
        n = np.shape(self.truth)[0]
        for name in ("decision", "top_belief", "detected"):
            shape = np.shape(getattr(self, name))
            if len(shape) != 2 or shape[0] != n or shape[1] < 1:
                raise ValueError(
                    f"{name} must have shape (episodes, samples) with episodes = len(truth) "
                    f">= 1, got {shape} for {np.shape(self.truth)} truths"
                )
        if np.shape(self.onset_step) != (n,):
            raise ValueError(f"onset_step must have shape ({n},), got {np.shape(self.onset_step)}")
        shapes = {np.shape(getattr(self, k)) for k in ("decision", "top_belief", "detected")}
        if len(shapes) != 1:
            raise ValueError(f"decision, top_belief and detected differ in shape: {shapes}")

    @property
    def n_samples(self) -> int:
        return int(self.decision.shape[1])

    def first_isolation(self, confidence: float, min_dwell: int) -> tuple[np.ndarray, np.ndarray]:
        """Sample and hypothesis of each episode's first isolation under the rule (-1: none).

        The rule is the isolator's: after detection, the same fault hypothesis is the most
        probable, with belief >= ``confidence``, for ``min_dwell`` consecutive samples.
        """
        c = _check_confidence(confidence)
        d = _check_dwell(min_dwell)
        n = self.truth.shape[0]
        ok = self.detected & (self.decision > 0) & (self.top_belief >= c)
        run = np.zeros(n, dtype=np.int64)
        prev = np.full(n, -1, dtype=np.int64)
        step = np.full(n, -1, dtype=np.int64)
        hyp = np.full(n, -1, dtype=np.int64)
        for k in range(self.n_samples):
            ck, jk = ok[:, k], self.decision[:, k].astype(np.int64)
            run = np.where(ck & (jk == prev), run + 1, np.where(ck, 1, 0))
            prev = np.where(ck, jk, -1)
            new = (step < 0) & (run >= d)
            step[new] = k
            hyp[new] = jk[new]
        return step, hyp

    def stop_table(
        self,
        confidences: Sequence[float] = DEFAULT_CONFIDENCES,
        dwells: Sequence[int] = DEFAULT_DWELLS,
        *,
        level: float = 0.95,
    ) -> Any:
        """Isolations, wrong isolations and their ``level`` upper bound for every rule.

        Returns a pandas DataFrame, one row per ``(confidence, min_dwell)``; the delay is the
        median of ``isolation_step - onset_step`` over correct isolations, in samples.
        """
        import pandas as pd

        lv = _check_level(level)
        rows = []
        for c in confidences:
            for d in dwells:
                step, hyp = self.first_isolation(c, d)
                made = step >= 0
                right = made & (hyp == self.truth)
                m, r = int(made.sum()), int(right.sum())
                delay = (step - self.onset_step)[right]
                rows.append(
                    {
                        "confidence": float(c),
                        "min_dwell": int(d),
                        "episodes": int(self.truth.size),
                        "isolations": m,
                        "correct_isolations": r,
                        "wrong_isolations": m - r,
                        "wrong_rate": (m - r) / m if m else math.nan,
                        "wrong_upper": _upper_bound(m - r, m, lv),
                        "delay_median_steps": float(np.median(delay)) if delay.size else math.nan,
                    }
                )
        return pd.DataFrame(rows, columns=list(_STOP_COLUMNS))


@dataclass(frozen=True)
class StopRule:
    """The stop rule chosen by :func:`choose_stop_rule`.

    Attributes
    ----------
    confidence, min_dwell : float, int
        The rule (arguments of :class:`NHMSActiveDiagnosisEnv`; :meth:`env_kwargs`).
    alpha, level : float
        Target wrong-isolation rate and the level of its one-sided upper bound.
    met : bool
        Whether some candidate's upper bound was <= alpha on the training episodes (if not,
        the rule with the smallest bound is returned).
    isolations, wrong_isolations : int
        On the training episodes, under the chosen rule.
    wrong_upper : float
        Their one-sided Clopper-Pearson upper bound.
    table : pandas.DataFrame
        Every candidate rule (:meth:`DecisionTrace.stop_table`).
    """

    confidence: float
    min_dwell: int
    alpha: float
    level: float
    met: bool
    isolations: int
    wrong_isolations: int
    wrong_upper: float
    table: Any = field(repr=False, compare=False)

    def env_kwargs(self) -> dict[str, Any]:
        """The rule as env arguments: ``{"confidence": ..., "min_dwell": ...}``."""
        return {"confidence": self.confidence, "min_dwell": self.min_dwell}

    def summary(self) -> str:
        verdict = "met" if self.met else "NOT met (the smallest bound is returned)"
        return (
            f"stop rule: belief >= {self.confidence:g} for {self.min_dwell} samples; "
            f"{self.wrong_isolations} wrong of {self.isolations} isolations on the training "
            f"episodes, {self.level:.0%} upper bound {self.wrong_upper:.3f} "
            f"(target {self.alpha:g}: {verdict})"
        )

    def plot(self, *, ax: Any = None) -> Any:
        """Wrong-isolation rate (with its upper bound) against the confidence, per dwell.

        Draws on ``ax`` when given, else on a new figure; returns the matplotlib Figure.
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.0)) if ax is None else ax.figure
        ax = fig.add_subplot() if ax is None else ax
        t = self.table
        for d, g in t.groupby("min_dwell"):
            x = 1.0 - g["confidence"].to_numpy()
            line = ax.plot(x, g["wrong_rate"], marker="o", label=f"dwell {d}")[0]
            ax.plot(x, g["wrong_upper"], ls=":", color=line.get_color())
        ax.axhline(self.alpha, color="k", lw=0.8, label=f"alpha {self.alpha:g}")
        ax.set_xscale("log")
        ax.set_xlabel("1 - confidence")
        ax.set_ylabel("wrong isolations / isolations (dotted: upper bound)")
        ax.legend(fontsize="small")
        return fig


def choose_stop_rule(
    trace: DecisionTrace,
    *,
    alpha: float = 0.05,
    level: float = 0.95,
    confidences: Sequence[float] = DEFAULT_CONFIDENCES,
    dwells: Sequence[int] = DEFAULT_DWELLS,
) -> StopRule:
    """Choose the stop rule that isolates the most episodes correctly at a bounded error.

    Among the candidate ``(confidence, min_dwell)`` rules whose wrong-isolation rate (wrong
    first isolations / first isolations) on ``trace`` has a one-sided Clopper-Pearson upper
    bound at ``level`` <= ``alpha``, return the one with the most correct isolations (ties:
    the shorter median delay, then the smaller confidence and dwell).

    Parameters
    ----------
    trace : DecisionTrace
        Training episodes (:func:`record_decisions`), not the ones the rule is judged on.
    alpha : float
        Target rate of wrong isolations among isolations, in (0, 1).
    level : float
        Confidence level of the upper bound, in (0, 1).
    confidences : sequence of float
        Candidate beliefs, each in (0.5, 1 - 1e-12] (as the env's ``confidence``).
    dwells : sequence of int
        Candidate dwells, samples, each >= 1.
    """
    if not isinstance(trace, DecisionTrace):
        raise TypeError(f"trace must be a DecisionTrace, got {type(trace).__name__}")
    a = _check_unit("alpha", alpha)
    lv = _check_level(level)
    cs = [_check_confidence(c) for c in _nonempty("confidences", confidences)]
    ds = [_check_dwell(d) for d in _nonempty("dwells", dwells)]
    table = trace.stop_table(cs, ds, level=lv)
    ok = table[table["wrong_upper"] <= a]
    met = not ok.empty
    if met:
        pick = ok.assign(_d=ok["delay_median_steps"].fillna(np.inf)).sort_values(
            ["correct_isolations", "_d", "confidence", "min_dwell"],
            ascending=[False, True, True, True],
            kind="stable",
        )
    else:
        pick = table.sort_values(["wrong_upper", "confidence", "min_dwell"], kind="stable")
    best = pick.iloc[0]
    return StopRule(
        confidence=float(best["confidence"]),
        min_dwell=int(best["min_dwell"]),
        alpha=a,
        level=lv,
        met=met,
        isolations=int(best["isolations"]),
        wrong_isolations=int(best["wrong_isolations"]),
        wrong_upper=float(best["wrong_upper"]),
        table=table,
    )


class _Recorder:
    def __init__(self) -> None:
        self.decision: list[np.ndarray] = []
        self.top: list[np.ndarray] = []
        self.detected: list[np.ndarray] = []

    def __call__(self, k: int, core: Any) -> None:
        iso = core.isolator
        j = iso.decisions
        self.decision.append(j.astype(np.int8))
        self.top.append(iso.belief[np.arange(j.size), j].copy())
        self.detected.append(iso.detected.copy())


def record_decisions(
    env_kwargs: Mapping[str, Any],
    policy: Policy,
    seeds: Sequence[int],
    *,
    batch: int = 256,
) -> DecisionTrace:
    """Run one episode per seed (as :func:`run_episodes`) and record the isolator's
    per-sample decisions; ``trace.episodes`` holds the outcome.

    Parameters
    ----------
    env_kwargs : mapping
        Arguments of :class:`NHMSActiveDiagnosisEnv`.
    policy : Policy
        Perturbation policy (copied per episode).
    seeds : sequence of int
        Episode seeds.
    batch : int
        Episodes stepped together.
    """
    seeds = _check_run_args(seeds, batch)
    parts, recs = [], []
    for i in range(0, len(seeds), batch):
        rec = _Recorder()
        parts.append(_run_chunk(env_kwargs, policy, seeds[i : i + batch], on_step=rec))
        recs.append(rec)
    ep = _concat(parts)

    def stack(name: str) -> np.ndarray:
        return np.concatenate([np.stack(getattr(r, name), axis=1) for r in recs])

    return DecisionTrace(
        truth=ep.truth,
        onset_step=ep.onset_step,
        decision=stack("decision"),
        top_belief=stack("top"),
        detected=stack("detected"),
        episodes=ep,
    )


def _nonempty(name: str, v: Sequence[Any]) -> list[Any]:
    if isinstance(v, str | bytes) or not isinstance(v, Sequence | np.ndarray) or len(v) == 0:
        raise ValueError(f"{name} must be a non-empty sequence, got {v!r}")
    return list(v)


def _check_unit(name: str, v: object) -> float:
    x = real_number(name, v)
    if not 0.0 < x < 1.0:
        raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
    return x


def _check_level(level: object) -> float:
    return _check_unit("level", level)


def _check_confidence(c: object) -> float:
    x = real_number("confidence", c)
    if not 0.5 < x <= _MAX_CONFIDENCE:
        raise ValueError(f"confidence must be a number in (0.5, 1 - 1e-12], got {c!r}")
    return x


def _check_dwell(d: object) -> int:
    what = "an integer in [1, 2**31]"
    n = positive_integer("min_dwell", d, what)
    if n > 2**31:
        raise ValueError(f"min_dwell must be {what}, got {d!r}")
    return n


#: Earlier names (issue 18's diagnoser calibration), kept as aliases of the ones that say
#: what they are: the isolation stop rule is chosen, not a calibration of a detector.
calibrate_isolation = choose_stop_rule
IsolationCalibration = StopRule
