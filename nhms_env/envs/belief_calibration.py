"""Reliability of the isolator's final belief, and its recalibration on training episodes.

:func:`reliability` bins decisions by their stated confidence (the belief of the decided
hypothesis) and reports, per bin, the count, the mean confidence and the observed accuracy,
with the expected calibration error (ECE: count-weighted mean of |accuracy - confidence|)
and the mean log score (log belief in the truth). ``.plot()`` draws the reliability diagram.

The isolator's belief is quasi-Bayesian (docs/envs.md, "The isolator"). Under the
benchmark's mismatch it is calibrated for the perturbations that excite the faults well
(ECE 0.02-0.05), but under white-noise perturbation the no-fault plant's mismatch is read as
a flow fault with confidence, and the ECE is 0.16 (benchmarks/results/active_diagnosis.md).
:func:`fit_belief_map` fits a map from the belief to a calibrated one on training episodes
of the scenario it will serve. By default (``method="temperature"``) it is the posterior mode
(the log score, with a weak N(0, 1) prior on log T) over two parameters:

* a **temperature** T, ``b_T ∝ b ** (1 / T)`` (T > 1 softens an overconfident belief; the
  ranking of the hypotheses, hence the decision, is unchanged);
* a **lapse** ε, ``(1 - ε) b_T + ε / K``: the probability that the bank's model is simply
  wrong about the episode, spread uniformly over the K hypotheses (it caps the confidence at
  ``1 - ε (K - 1) / K``, and keeps a truth the bank gave belief 0 from costing an infinite
  log score).

``method="isotonic"`` instead maps the top belief through a non-decreasing step function of
the accuracy observed at it (isotonic regression), which bends each confidence level on its
own. Neither changes a decision (the isolator's rule: the first hypothesis within 1e-6 of the
largest; a temperature keeps the order of the beliefs, though two within 1e-6 of each other
before may differ by more after, or the reverse, at an extreme T); both make the stated
confidences mean what they say, in the scenario they were fitted on. Check on held-out
episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import positive_integer

__all__ = ["BeliefMap", "Reliability", "fit_belief_map", "reliability"]

_LOG_T = (math.log(0.01), math.log(100.0))  #: bounds of log T in the fit
#: sd of the N(0, sd^2) prior on log T: keeps T finite when every training decision is right
#: (the likelihood alone then sharpens without end); negligible once the data are mixed
_LOG_T_PRIOR_SD = 1.0
_LOGIT_EPS = (-25.0, 0.0)  #: bounds of logit(lapse): at most 1/2


_TIE_RTOL = 1e-6  #: as the isolator: beliefs this close to the largest are a tie


def _decisions(b: np.ndarray) -> np.ndarray:
    """The isolator's decision per row: the first hypothesis within 1e-6 of the largest."""
    return np.asarray((b >= b.max(axis=1, keepdims=True) * (1.0 - _TIE_RTOL)).argmax(axis=1))


def _check_beliefs(belief: object, truth: object) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(belief)
    if b.dtype.kind not in "fiu" or b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 2:
        raise ValueError(
            f"belief must be a real array of shape (episodes >= 1, hypotheses >= 2), got "
            f"shape {b.shape} of dtype {b.dtype}"
        )
    b = b.astype(np.float64)
    if not np.all(np.isfinite(b)) or np.any(b < 0):
        raise ValueError("belief must hold finite, non-negative numbers")
    s = b.sum(axis=1)
    if not np.allclose(s, 1.0, rtol=0.0, atol=1e-6):
        raise ValueError(f"every belief row must sum to 1 (within 1e-6), got sums {s.min()}..")
    t = np.asarray(truth)
    if t.dtype.kind not in "iu" or t.shape != (b.shape[0],):
        raise ValueError(
            f"truth must be integer hypothesis indices of shape ({b.shape[0]},), got shape "
            f"{t.shape} of dtype {t.dtype}"
        )
    if np.any(t < 0) or np.any(t >= b.shape[1]):
        raise ValueError(f"truth must index the {b.shape[1]} hypotheses, got {t.min()}..{t.max()}")
    return b / s[:, None], t.astype(np.int64)


@dataclass(frozen=True)
class Reliability:
    """Reliability of a set of beliefs: :func:`reliability`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per non-empty confidence bin: ``n``, mean ``confidence``, ``accuracy``.
    ece : float
        Expected calibration error (0 is perfect).
    log_score : float
        Mean log belief in the truth (0 is perfect; floored at log 1e-6 per episode).
    accuracy : float
        Fraction of decisions (most probable hypotheses) that are right.
    """

    table: Any = field(repr=False)
    ece: float
    log_score: float
    accuracy: float

    def plot(self, title: str | None = None, *, ax: Any = None) -> Any:
        """The reliability diagram (accuracy against confidence per bin, point size ~ count).

        Draws on ``ax`` when given, else on a new figure; returns the matplotlib Figure.
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(4.5, 4.5)) if ax is None else ax.figure
        ax = fig.add_subplot() if ax is None else ax
        t = self.table
        ax.plot([0, 1], [0, 1], color="k", lw=0.8, label="calibrated")
        size = 20 + 200 * t["n"] / max(1, int(t["n"].max()))
        ax.scatter(t["confidence"], t["accuracy"], s=size, zorder=3, label="bins")
        ax.set_xlabel("stated confidence")
        ax.set_ylabel("observed accuracy")
        ax.set_xlim(0, 1.02)
        ax.set_ylim(0, 1.02)
        ax.set_title(title or f"ECE {self.ece:.3f}, log score {self.log_score:.3f}")
        ax.legend(loc="upper left", fontsize="small")
        return fig


def reliability(belief: object, truth: object, *, bins: int = 10) -> Reliability:
    """Reliability table, ECE and log score of beliefs over K hypotheses.

    Parameters
    ----------
    belief : array_like, shape (episodes, K)
        Final beliefs (rows sum to 1).
    truth : array_like of int, shape (episodes,)
        Index of the true hypothesis.
    bins : int
        Equal-width confidence bins from 1/K to 1 (a decision is never less confident).
    """

    b, t = _check_beliefs(belief, truth)
    if positive_integer("bins", bins, "an integer in [1, 1e6]") > 10**6:
        raise ValueError(f"bins must be an integer in [1, 1e6], got {bins!r}")
    n, k = b.shape
    decision = _decisions(b)
    correct = decision == t
    table, ece = _binned(b[np.arange(n), decision], correct, k, int(bins))
    return Reliability(
        table=table, ece=ece, log_score=_log_score(b, t), accuracy=float(correct.mean())
    )


def _binned(conf: np.ndarray, correct: np.ndarray, k: int, bins: int) -> tuple[Any, float]:
    """Reliability table of decisions (``conf``: stated confidence, ``correct``: right?) over
    ``k`` hypotheses in ``bins`` equal bins from 1/k to 1, and the ECE."""
    import pandas as pd

    conf = np.asarray(conf, dtype=np.float64)
    correct = np.asarray(correct, dtype=bool)
    edges = np.linspace(1.0 / k, 1.0, bins + 1)
    idx = np.clip(np.digitize(conf, edges[1:-1]), 0, bins - 1)
    g = pd.DataFrame({"bin": idx, "confidence": conf, "correct": correct}).groupby("bin")
    table = pd.DataFrame(
        {"n": g.size(), "confidence": g["confidence"].mean(), "accuracy": g["correct"].mean()}
    )
    last = bins - 1
    table.index = [
        f"[{edges[j]:.2f}, {edges[j + 1]:.2f}{']' if j == last else ')'}" for j in table.index
    ]
    ece = float((table["n"] * (table["confidence"] - table["accuracy"]).abs()).sum() / conf.size)
    return table, ece


def _recalibrate(b: np.ndarray, temperature: float, lapse: float) -> np.ndarray:
    with np.errstate(divide="ignore"):
        z = np.log(b) / temperature
    z -= z.max(axis=1, keepdims=True)
    p = np.exp(z)
    p /= p.sum(axis=1, keepdims=True)
    return (1.0 - lapse) * p + lapse / b.shape[1]


@dataclass(frozen=True)
class BeliefMap:
    """The fitted map of :func:`fit_belief_map`.

    Attributes
    ----------
    temperature : float
        T in ``b ** (1 / T)`` (1: unchanged; > 1: softened).
    lapse : float
        ε, the uniform share (0 when fitted without a lapse).
    episodes : int
        Training episodes.
    log_score_before, log_score_after : float
        Mean log belief in the truth on the training episodes, before and after (floored at
        log 1e-6 per episode, as :func:`reliability`).
    method : str
        ``"temperature"`` or ``"isotonic"``.
    knots : tuple of ndarray or None
        The isotonic map's knots (top belief, calibrated top belief); None otherwise.
    """

    temperature: float
    lapse: float
    episodes: int
    log_score_before: float
    log_score_after: float
    method: str = "temperature"
    knots: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    def apply(self, belief: object) -> np.ndarray:
        """Recalibrated beliefs, same shape; the most probable hypothesis is unchanged."""
        b = np.asarray(belief)
        if b.ndim != 2:
            raise ValueError(f"belief must have shape (episodes, hypotheses), got {b.shape}")
        b, _ = _check_beliefs(b, np.zeros(b.shape[0], dtype=np.int64))
        if self.method == "isotonic":
            assert self.knots is not None
            return _remap_top(b, *self.knots)
        return _recalibrate(b, self.temperature, self.lapse)

    def summary(self) -> str:
        if self.method == "isotonic":
            n_knots = 0 if self.knots is None else self.knots[0].size
            what = f"isotonic map of the top belief ({n_knots} knots)"
        else:
            what = f"temperature {self.temperature:.3g}, lapse {self.lapse:.3g}"
        return (
            f"belief recalibration: {what} on {self.episodes} training episodes (log score "
            f"{self.log_score_before:.3f} -> {self.log_score_after:.3f})"
        )


def _remap_top(b: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Replace each row's top belief c by the map's g(c) (linear between the knots, constant
    beyond), rescale the others to share 1 - g(c) in their proportions (uniformly when they
    were all 0), never letting g(c) fall below the largest other belief (the decision)."""
    n, k = b.shape
    rows = np.arange(n)
    top = _decisions(b)
    c = b[rows, top]
    others = b.copy()
    others[rows, top] = 0.0
    rest = others.sum(axis=1)
    second = others.max(axis=1)
    g = np.interp(c, x, y)
    # g > second (1 - g) / rest keeps the top the largest after rescaling (g > 1/k when the
    # others were all 0 and share 1 - g evenly)
    with np.errstate(divide="ignore", invalid="ignore"):
        keep = np.where(rest > 0, second / (rest + second), 1.0 / k) * (1.0 + 1e-9)
    g = np.clip(np.maximum(g, keep), 1.0 / k, 1.0)
    # proportions first (each <= 1): (1 - g) / rest overflows for a subnormal rest
    with np.errstate(divide="ignore", invalid="ignore"):
        prop = np.where(rest[:, None] > 0, others / rest[:, None], 0.0)
    out = prop * (1.0 - g)[:, None]
    flat = rest <= 0
    out[flat] = ((1.0 - g[flat]) / (k - 1))[:, None]
    out[rows, top] = g
    return np.asarray(out)


def fit_belief_map(
    belief: object, truth: object, *, lapse: bool = True, method: str = "temperature"
) -> BeliefMap:
    """Fit a temperature and a lapse (or an isotonic map) to training beliefs.

    The estimate is the posterior mode under a N(0, 1) prior on log T (and a flat one on
    the lapse's logit): with every training decision right and confident, the likelihood
    alone would sharpen without end.

    Parameters
    ----------
    belief : array_like, shape (episodes, K)
        Final beliefs of training episodes (``EpisodeBatch.belief``), from the scenario the
        map will serve, not the episodes it is judged on.
    truth : array_like of int, shape (episodes,)
        Index of each episode's true hypothesis (``EpisodeBatch.truth``).
    lapse : bool
        Fit the lapse ε too (default). Without it, a truth of belief exactly 0 cannot be
        fitted, and is refused.
    method : {"temperature", "isotonic"}
        ``"temperature"``: the two-parameter map above. ``"isotonic"``: a non-decreasing map
        of the top belief to the accuracy observed at it (isotonic regression on the training
        decisions, each pooled block's accuracy shrunk to ``(right + 1) / (n + 2)`` so that no
        confidence becomes exactly 0 or 1; the other hypotheses keep their proportions). It
        bends each confidence level on its own, where a temperature bends all together, but
        needs more training episodes (hundreds) to be smooth; ``lapse`` is then unused.
    """
    from scipy.optimize import minimize

    b, t = _check_beliefs(belief, truth)
    if not isinstance(lapse, bool):
        raise ValueError(f"lapse must be True or False, got {lapse!r}")
    if method not in ("temperature", "isotonic"):
        raise ValueError(f"method must be 'temperature' or 'isotonic', got {method!r}")
    n = b.shape[0]
    rows = np.arange(n)
    if method == "isotonic":
        knots = _isotonic_knots(b, t)
        return BeliefMap(
            temperature=1.0,
            lapse=0.0,
            episodes=n,
            log_score_before=_log_score(b, t),
            log_score_after=_log_score(_remap_top(b, *knots), t),
            method="isotonic",
            knots=knots,
        )
    if not lapse and np.any(b[rows, t] == 0.0):
        raise ValueError(
            f"{int(np.sum(b[rows, t] == 0.0))} episodes give their truth belief 0: no "
            "temperature can fit them; use lapse=True"
        )

    def nll(x: np.ndarray) -> float:
        eps = 1.0 / (1.0 + math.exp(-x[1])) if lapse else 0.0
        p = _recalibrate(b, math.exp(x[0]), eps)[rows, t]
        with np.errstate(divide="ignore"):
            return float(-np.log(p).sum() + 0.5 * (x[0] / _LOG_T_PRIOR_SD) ** 2) / n

    x0 = np.array([0.0, -6.0 if lapse else 0.0])
    bounds = [_LOG_T, _LOGIT_EPS if lapse else (0.0, 0.0)]
    starts = (x0, x0 + np.array([1.5, 0.0]))  # T near 1 and near 4.5: the fit is 2-D, cheap
    fit = min(
        (minimize(nll, s, method="L-BFGS-B", bounds=bounds) for s in starts), key=lambda r: r.fun
    )
    temperature = math.exp(float(fit.x[0]))
    eps = 1.0 / (1.0 + math.exp(-float(fit.x[1]))) if lapse else 0.0
    after = _recalibrate(b, temperature, eps)
    return BeliefMap(
        temperature=temperature,
        lapse=eps,
        episodes=n,
        log_score_before=_log_score(b, t),
        log_score_after=_log_score(after, t),
    )


def _log_score(b: np.ndarray, t: np.ndarray) -> float:
    """Mean log belief in the truth, floored at log 1e-6 per episode (as :func:`reliability`)."""
    return float(np.log(np.maximum(b[np.arange(t.size), t], 1e-6)).mean())


def _isotonic_knots(b: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knots (top belief, calibrated top belief) of the isotonic map, one per pooled block."""
    from scipy.optimize import isotonic_regression

    top = _decisions(b)
    c = b[np.arange(t.size), top]
    right = (top == t).astype(np.float64)
    x, inv = np.unique(c, return_inverse=True)
    count = np.bincount(inv).astype(np.float64)
    hits = np.bincount(inv, weights=right)
    fit = isotonic_regression(hits / count, weights=count, increasing=True).x
    # pooled blocks share one fitted value: shrink each block's accuracy towards 1/2
    block = np.concatenate([[0], np.cumsum(np.diff(fit) != 0)])
    n_b = np.bincount(block, weights=count)
    k_b = np.bincount(block, weights=hits)
    y = np.maximum.accumulate(((k_b + 1.0) / (n_b + 2.0))[block])
    return x, y


#: Earlier names, kept as aliases: the result is a map applied to beliefs.
calibrate_belief = fit_belief_map
BeliefCalibration = BeliefMap
