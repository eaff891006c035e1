"""From the isolator's sums to the posterior: magnitude fit, temper, Bayes factors (batched).

Shapes: B episodes, V = 2 x 6 variants (the six fault kinds present before the episode, then
with the estimated onset), D nuisance directions, G grid nodes of a kind's magnitude.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .._validate import number
from ..faults import BUILTIN_FAULTS
from . import _evidence as ev
from ._bank import NOMINAL, NUISANCE_NAMES
from .fault_sampler import HYPOTHESES

__all__ = [
    "DEFAULT_NUISANCE",
    "Fit",
    "check_number",
    "fit",
    "log_bayes_factors",
    "log_prior",
    "magnitude_grid",
    "moderated_softmax",
    "no_fault_stats",
    "nuisance_log_sd",
    "temper",
]

_DECLARED = {k.name: k for k in BUILTIN_FAULTS}

#: Default nuisance prior: relative sd of c_L, the flow gain and beta (issue 12's mismatch).
DEFAULT_NUISANCE: dict[str, float] = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}


def magnitude_grid(kind: str, lo: float, hi: float, size: int) -> np.ndarray:
    """Magnitude grid (theta units) covering the prior range widened by a quarter each side
    (both signs for the sensor biases)."""
    w = hi - lo
    a, b = lo - 0.25 * w, hi + 0.25 * w
    nom = NOMINAL.get(kind, 0.0)
    fk = _DECLARED[kind]
    if fk.mode == "scale":  # a multiplier stays positive
        a = max(a, 1e-3)
    elif lo > 0.0 and not fk.signed:  # so does an addition whose whole range is positive
        a = max(a, 1e-6)
    g = np.linspace(a, b, size) - nom
    if fk.signed:
        g = np.concatenate([-g[::-1], g])
    return g


class Fit:
    """Nuisance posterior and the maximum-likelihood magnitude of every variant."""

    def __init__(self, s: ev.Sums, m: np.ndarray, p0_inv: np.ndarray, grids: list) -> None:
        self.M, self.u0, self.d0 = ev.posterior_nuisance(s, m, p0_inv)
        self.k = ev.quartic(s, m, self.M, self.u0)
        self.theta = fit(self.k, grids)
        t = self.theta
        v = self.u0[:, None, :] - s.c1 * t[..., None] - s.c2 * (t * t)[..., None]
        # posterior-mean nuisance of each variant at its fitted magnitude
        self.delta = m[:, None, :] + np.einsum("bij,bvj->bvi", self.M, v)
        self.loglik = ev.poly(self.k, t)


def fit(k: tuple[np.ndarray, ...], grids: list[np.ndarray]) -> np.ndarray:
    """Maximum-likelihood theta (B,V): grid maximum refined by Newton steps on the quartic,
    kept between the neighbouring nodes (so the residual is not inflated by the spacing)."""
    nk = len(grids)
    th = np.empty(k[0].shape)
    for j, g in enumerate(grids):
        cols = [j, nk + j]
        kj = tuple(a[:, cols, None] for a in k)
        i = ev.poly(kj, g).argmax(axis=-1)
        lo = g[np.maximum(i - 1, 0)]
        hi = g[np.minimum(i + 1, g.size - 1)]
        t = g[i]
        kk = tuple(a[:, cols] for a in k)
        best = ev.poly(kk, t)
        for _ in range(3):
            d1, d2 = ev.dpoly(kk, t)
            with np.errstate(divide="ignore", invalid="ignore"):
                tn = np.clip(np.where(d2 < 0, t - d1 / d2, t), lo, hi)
            v = ev.poly(kk, tn)
            better = v > best
            t = np.where(better, tn, t)
            best = np.where(better, v, best)
        th[:, cols] = t
    return th


def no_fault_stats(s: ev.Sums, d0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residual sum of squares and lag-1 sum of the no-fault model at the nuisance mean."""
    rss = s.E - 2.0 * (d0 * s.be).sum(-1) + np.einsum("bi,bij,bj->b", d0, s.A, d0)
    lss = 0.5 * (s.LSS + np.swapaxes(s.LSS, -1, -2))
    lag = s.Lee - (d0 * s.LeS).sum(-1) + np.einsum("bi,bij,bj->b", d0, lss, d0)
    return rss, lag


def temper(
    s: ev.Sums, f: Fit, n: np.ndarray, usable: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dispersion, lag-1 autocorrelation and the AR(1) temper ``dispersion (1+rho)/(1-rho)``
    of the best-fitting model's residual (no fault or a usable variant), per episode."""
    rss, lag = ev.residual_stats(s, f.theta, f.delta)
    rss = np.where(usable, rss, np.inf)
    rss0, lag0 = no_fault_stats(s, f.d0)
    rss = np.concatenate([rss0[:, None], rss], axis=1)
    lag = np.concatenate([lag0[:, None], lag], axis=1)
    rows = np.arange(rss.shape[0])
    best = rss.argmin(axis=1)
    r = np.maximum(rss[rows, best], 1e-300)
    ok = n >= 2
    nn = n.astype(np.float64)
    disp = np.where(ok, np.maximum(1.0, r / (2.0 * np.maximum(nn, 1.0))), 1.0)
    rho = np.where(ok, np.clip(lag[rows, best] / r * nn / np.maximum(nn - 1.0, 1.0), 0, 0.999), 0)
    return disp, rho, disp * (1.0 + rho) / (1.0 - rho)


def log_bayes_factors(
    f: Fit, temper: np.ndarray, grids: list[np.ndarray], spacing: np.ndarray
) -> np.ndarray:
    """Log Bayes factor (B,V) of every variant against no fault with the log-likelihood
    divided by ``temper`` (B,V), the magnitude integrated over its uniform prior: on the grid,
    or by Laplace's method once the likelihood is narrower than the grid spacing."""
    nk = len(grids)
    out = np.empty(temper.shape)
    for j, g in enumerate(grids):
        cols = [j, nk + j]
        T = temper[:, cols]
        kj = tuple(a[:, cols, None] for a in f.k)
        on_grid = ev.log_mean_exp(ev.poly(kj, g) / T[..., None])
        kk = tuple(a[:, cols] for a in f.k)
        t = f.theta[:, cols]
        _, d2 = ev.dpoly(kk, t)
        curv = np.maximum(-d2 / T, 1e-300)
        h = spacing[j]
        narrow = (-d2 > 0) & (1.0 / np.sqrt(curv) < 2.0 * h)
        lap = f.loglik[:, cols] / T + 0.5 * (ev.LOG_2PI - np.log(curv)) - math.log(h * g.size)
        out[:, cols] = np.where(narrow, lap, on_grid)
    return out


def check_number(name: str, v: object, lo: float, hi: float, *, open_lo: bool = True) -> float:
    """``v`` as a finite float in ``(lo, hi]`` (``[lo, hi]`` with ``open_lo=False``)."""
    what = f"a number in {'(' if open_lo else '['}{lo}, {hi}]"
    return number(
        name, v, what, lambda x: math.isfinite(x) and (x > lo if open_lo else x >= lo) and x <= hi
    )


def moderated_softmax(logits: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Softmax of logits known only to +- ``sd`` (rows): each gap to the largest logit is
    shrunk by ``1 / sqrt(1 + pi/8 (sd_h^2 + sd_top^2))`` (MacKay's probit approximation of a
    Gaussian-uncertain logistic), so two hypotheses with evidence 650 +- 13 nats apart by 7
    share the belief instead of the 7 nats naming one."""
    top = np.nanargmax(np.where(np.isfinite(logits), logits, -np.inf), axis=1)
    rows = np.arange(logits.shape[0])
    lt = logits[rows, top][:, None]
    st = sd[rows, top][:, None]
    sd = np.where(np.isfinite(sd), sd, 0.0)
    with np.errstate(invalid="ignore"):
        gap = (lt - logits) / np.sqrt(1.0 + np.pi / 8.0 * (sd * sd + st * st))
    p = np.exp(-np.where(np.isfinite(gap), gap, np.inf))
    return np.asarray(p / p.sum(axis=1, keepdims=True))


def log_prior(prior: Mapping[str, float] | None) -> np.ndarray:
    pr = np.full(len(HYPOTHESES), 1.0 / len(HYPOTHESES))
    if prior is not None:
        unknown = set(prior) - set(HYPOTHESES)
        if unknown:
            raise ValueError(f"prior keys must be in {HYPOTHESES}, got {sorted(unknown)}")
        pr = np.array([float(prior.get(h, 0.0)) for h in HYPOTHESES])
        if not (np.isfinite(pr).all() and (pr >= 0).all() and pr.sum() > 0):
            raise ValueError(f"prior must be non-negative with a positive sum, got {prior!r}")
        pr = pr / pr.sum()
    with np.errstate(divide="ignore"):
        return np.log(pr)


def nuisance_log_sd(nuisance: Mapping[str, float] | None) -> dict[str, float]:
    """Relative sds -> log-normal log-sds (``sqrt(log(1 + r^2))``)."""
    nz = dict(DEFAULT_NUISANCE if nuisance is None else nuisance)
    for k, v in nz.items():
        if k not in NUISANCE_NAMES:
            raise ValueError(f"nuisance keys must be in {NUISANCE_NAMES}, got {k!r}")
        check_number(f"nuisance[{k!r}]", v, 0.0, 1.0, open_lo=False)
    return {k: math.sqrt(math.log1p(float(v) ** 2)) for k, v in nz.items()}
