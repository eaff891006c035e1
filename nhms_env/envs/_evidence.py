"""Sufficient statistics and the marginal likelihood of the isolator (batched over episodes).

Measurement model of fault variant v (a fault kind with an onset model) for one episode::

    e_k = y_k - c_k = S1_vk theta + S2_vk theta^2 + N_k delta + n_k,   n_k ~ N(0, W^-1)

``c_k`` is the bank's centre copy (the plant at the current nuisance centre, no fault), ``N_k``
(3 x 2) the sensitivity of the outputs to the nuisance ``delta`` (log-factors of c_L, flow gain
and beta relative to the centre), ``S1, S2`` the fault signature's quadratic fit in the fault
parameter ``theta``. The nuisance has the Gaussian prior ``delta ~ N(m, P0)`` (``m = -centre``:
the prior is centred on the nominal model), so it is integrated out exactly; what is left is a
quartic in theta whose coefficients come from running sums (O(1) per sample). Lag-1 cross sums
give every variant's residual autocovariance at any (theta, delta), for the quasi-likelihood
temper.

Every function works on arrays with any leading batch shape; ``increments`` also takes a
leading time axis (summed), so a replayed history is summed in one call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.stats import chi2

__all__ = ["LAG_KEYS", "Sums", "increments", "quartic", "residual_stats", "sandwich"]

#: The lag-1 cross sums (zero for the first sample of an episode).
LAG_KEYS = ("Lee", "Le1", "Le2", "L11", "L12", "L22", "LeS", "LSS", "LS1", "LS2")


@dataclass
class Sums:
    """Running sums of one batch of episodes (B episodes, V variants, D nuisance directions)."""

    E: np.ndarray  # (B,)      sum e'We
    be: np.ndarray  # (B,D)    sum N W e
    A: np.ndarray  # (B,D,D)   sum N W N'
    b1: np.ndarray  # (B,V)    sum S1'We
    b2: np.ndarray  # (B,V)
    a11: np.ndarray  # (B,V)   sum S1'WS1
    a12: np.ndarray  # (B,V)
    a22: np.ndarray  # (B,V)
    c1: np.ndarray  # (B,V,D)  sum N W S1
    c2: np.ndarray  # (B,V,D)
    Lee: np.ndarray  # (B,)    lag-1 cross sums (see residual_stats)
    Le1: np.ndarray  # (B,V)
    Le2: np.ndarray  # (B,V)
    L11: np.ndarray  # (B,V)
    L12: np.ndarray  # (B,V)
    L22: np.ndarray  # (B,V)
    LeS: np.ndarray  # (B,D)
    LSS: np.ndarray  # (B,D,D)
    LS1: np.ndarray  # (B,V,D)
    LS2: np.ndarray  # (B,V,D)

    @classmethod
    def zeros(cls, b: int, v: int, d: int) -> Sums:
        shapes = {
            "E": (b,),
            "be": (b, d),
            "A": (b, d, d),
            "c1": (b, v, d),
            "c2": (b, v, d),
            "Lee": (b,),
            "LeS": (b, d),
            "LSS": (b, d, d),
            "LS1": (b, v, d),
            "LS2": (b, v, d),
        }
        return cls(**{f.name: np.zeros(shapes.get(f.name, (b, v))) for f in fields(cls)})

    def add(self, inc: dict[str, np.ndarray], rows: np.ndarray | slice = slice(None)) -> None:
        for f in fields(self):
            getattr(self, f.name)[rows] += inc[f.name]

    def set_rows(self, other: dict[str, np.ndarray], rows: np.ndarray) -> None:
        for f in fields(self):
            getattr(self, f.name)[rows] = other[f.name]

    def clear_rows(self, rows: np.ndarray | slice) -> None:
        for f in fields(self):
            getattr(self, f.name)[rows] = 0.0


def increments(
    w: np.ndarray,
    e: np.ndarray,
    N: np.ndarray,
    S1: np.ndarray,
    S2: np.ndarray,
    prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None,
    time_axis: bool = False,
) -> dict[str, np.ndarray]:
    """The sums' increments of one sample (or, with ``time_axis``, of samples along axis 0).

    Shapes (after an optional leading time axis): ``e`` (B,2), ``N`` (B,D,2), ``S1, S2``
    (B,V,2); ``prev`` the same arrays one sample earlier (None: no lag terms). ``w`` (B,2) or
    (2,) is the inverse noise variance per output.
    """
    we = e * w
    wv = w[..., None, :]  # against (..., D or V, 2)
    out = {
        "E": (e * we).sum(-1),
        "be": (N * we[..., None, :]).sum(-1),
        "A": np.einsum("...ic,...jc->...ij", N * wv, N),
        "b1": (S1 * we[..., None, :]).sum(-1),
        "b2": (S2 * we[..., None, :]).sum(-1),
        "a11": (S1 * wv * S1).sum(-1),
        "a12": (S1 * wv * S2).sum(-1),
        "a22": (S2 * wv * S2).sum(-1),
        "c1": np.einsum("...ic,...vc->...vi", N * wv, S1),
        "c2": np.einsum("...ic,...vc->...vi", N * wv, S2),
    }
    if prev is None:
        z = np.zeros_like
        out.update(
            Lee=z(out["E"]), Le1=z(out["b1"]), Le2=z(out["b1"]), L11=z(out["b1"]),
            L12=z(out["b1"]), L22=z(out["b1"]), LeS=z(out["be"]), LSS=z(out["A"]),
            LS1=z(out["c1"]), LS2=z(out["c1"]),
        )  # fmt: skip
    else:
        pe, pN, p1, p2 = prev
        wpe = pe * w
        out.update(
            Lee=(e * wpe).sum(-1),
            Le1=(S1 * wpe[..., None, :]).sum(-1) + (p1 * we[..., None, :]).sum(-1),
            Le2=(S2 * wpe[..., None, :]).sum(-1) + (p2 * we[..., None, :]).sum(-1),
            L11=(S1 * wv * p1).sum(-1),
            L12=(S1 * wv * p2).sum(-1) + (S2 * wv * p1).sum(-1),
            L22=(S2 * wv * p2).sum(-1),
            LeS=(N * wpe[..., None, :]).sum(-1) + (pN * we[..., None, :]).sum(-1),
            LSS=np.einsum("...ic,...jc->...ij", N * wv, pN),
            LS1=np.einsum("...ic,...vc->...vi", N * wv, p1)
            + np.einsum("...ic,...vc->...vi", pN * wv, S1),
            LS2=np.einsum("...ic,...vc->...vi", N * wv, p2)
            + np.einsum("...ic,...vc->...vi", pN * wv, S2),
        )
    if time_axis:
        out = {k: v.sum(axis=0) for k, v in out.items()}
    return out


def _qf(x: np.ndarray, M: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x' M y over the last axis, batched: x (B,V,D), M (B,D,D), y (B,V,D) or (B,1,D)."""
    return np.einsum("bvi,bij,bvj->bv", x, M, y)


def posterior_nuisance(s: Sums, m: np.ndarray, p0_inv: np.ndarray) -> tuple[np.ndarray, ...]:
    """Posterior covariance M (B,D,D), ``u0 = be - A m`` (B,D) and the no-fault posterior mean
    of the nuisance ``m + M u0`` (B,D)."""
    M = np.linalg.inv(s.A + p0_inv)
    u0 = s.be - np.einsum("bij,bj->bi", s.A, m)
    return M, u0, m + np.einsum("bij,bj->bi", M, u0)


def quartic(
    s: Sums, m: np.ndarray, M: np.ndarray, u0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients (each (B,V)) of the log marginal likelihood ratio of variant v against no
    fault, ``b1 t + b2 t^2 + b3 t^3 + b4 t^4``, with the nuisance integrated out."""
    mm = m[:, None, :]
    Mc1 = np.einsum("bij,bvj->bvi", M, s.c1)
    Mc2 = np.einsum("bij,bvj->bvi", M, s.c2)
    Mu = np.einsum("bij,bj->bi", M, u0)[:, None, :]
    c1Mc1 = (s.c1 * Mc1).sum(-1)
    c1Mc2 = (s.c1 * Mc2).sum(-1)
    c2Mc2 = (s.c2 * Mc2).sum(-1)
    k1 = s.b1 - (mm * s.c1).sum(-1) - (s.c1 * Mu).sum(-1)
    k2 = s.b2 - 0.5 * s.a11 - (mm * s.c2).sum(-1) + 0.5 * c1Mc1 - (s.c2 * Mu).sum(-1)
    k3 = -s.a12 + c1Mc2
    k4 = 0.5 * (c2Mc2 - s.a22)
    return k1, k2, k3, k4


def residual_stats(s: Sums, theta: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residual sum of squares and lag-1 cross sum of ``r = e - S1 t - S2 t^2 - N delta`` for
    every variant at ``theta`` (B,V) and ``delta`` (B,V,D), noise-weighted."""
    t = theta
    t2 = t * t
    bed = (delta * (s.be[:, None, :] - s.c1 * t[..., None] - s.c2 * t2[..., None])).sum(-1)
    dAd = np.einsum("bvi,bij,bvj->bv", delta, s.A, delta)
    rss = (
        s.E[:, None]
        - 2.0 * (s.b1 * t + s.b2 * t2)
        + (s.a11 * t2 + 2.0 * s.a12 * t2 * t + s.a22 * t2 * t2)
        - 2.0 * bed
        + dAd
    )
    lss = 0.5 * (s.LSS + np.swapaxes(s.LSS, -1, -2))
    lag = (
        s.Lee[:, None]
        - t * s.Le1
        - t2 * s.Le2
        + t2 * s.L11
        + t2 * t * s.L12
        + t2 * t2 * s.L22
        - (delta * s.LeS[:, None, :]).sum(-1)
        + np.einsum("bvi,bij,bvj->bv", delta, lss, delta)
        + t * (delta * s.LS1).sum(-1)
        + t2 * (delta * s.LS2).sum(-1)
    )
    return rss, lag


def log_mean_exp(x: np.ndarray, axis: int = -1) -> np.ndarray:
    m = x.max(axis=axis, keepdims=True)
    return np.squeeze(m, axis) + np.log(np.exp(x - m).mean(axis=axis))


def poly(k: tuple[np.ndarray, ...], t: np.ndarray) -> np.ndarray:
    """``k1 t + k2 t^2 + k3 t^3 + k4 t^4`` with k_i broadcast against t."""
    k1, k2, k3, k4 = k
    return t * (k1 + t * (k2 + t * (k3 + t * k4)))


def dpoly(k: tuple[np.ndarray, ...], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivative of :func:`poly`."""
    k1, k2, k3, k4 = k
    return (
        k1 + t * (2.0 * k2 + t * (3.0 * k3 + t * 4.0 * k4)),
        2.0 * k2 + t * (6.0 * k3 + t * 12.0 * k4),
    )


LOG_2PI = math.log(2.0 * math.pi)


#: Sums kept per time block for the sandwich temper (see :func:`sandwich`).
BLOCK_KEYS = ("be", "A", "b1", "b2", "a11", "a12", "a22", "c1", "c2")


def block_zeros(b: int, nb: int, v: int, d: int) -> dict[str, np.ndarray]:
    """Per-block sums: (B, nb, D), (B, nb, D, D), (B, nb, V) and (B, nb, V, D)."""
    shapes = {"be": (b, nb, d), "A": (b, nb, d, d), "c1": (b, nb, v, d), "c2": (b, nb, v, d)}
    return {k: np.zeros(shapes.get(k, (b, nb, v))) for k in BLOCK_KEYS}


def sandwich(
    blocks: dict[str, np.ndarray],
    s: Sums,
    p0_inv: np.ndarray,
    theta: np.ndarray,
    delta: np.ndarray,
) -> np.ndarray:
    """Empirical over model-based variance of each variant's efficient score for theta (B,V),
    >= 1.

    The score of theta at (theta, delta), made orthogonal to the nuisance's score (the
    *efficient* score: what the nuisance cannot absorb), splits into per-block contributions
    ``g_b``; under the model they are independent with variance ``I_b`` (the block's
    efficient information), so ``sum g_b^2 / sum I_b`` estimates how much the unmodelled,
    time-correlated part of the residual inflates the score's variance (a batch-means
    sandwich estimator, as in Chandler & Bate's adjustment of a misspecified likelihood). A
    variant whose signature lies almost inside the nuisance's span has little efficient
    information, so linearisation error alone gives it a large factor.
    """
    t = theta[:, None, :]  # (B,1,V)
    t2 = t * t
    dl = delta[:, None, :, :]  # (B,1,V,D)
    cross = s.c1 + 2.0 * theta[..., None] * s.c2  # (B,V,D): total I_theta,delta
    Lb = np.matmul(cross, np.linalg.inv(s.A + p0_inv))[:, None]  # (B,1,V,D)
    cb = blocks["c1"] + 2.0 * t[..., None] * blocks["c2"]  # (B,nb,V,D)
    LA = np.matmul(Lb, blocks["A"])  # (B,nb,V,D): L A_b
    # theta score minus L x the nuisance score, N W (e - d(theta) - N delta), per block
    g = (
        blocks["b1"]
        + 2.0 * t * blocks["b2"]
        - (blocks["a11"] * t + 3.0 * blocks["a12"] * t2 + 2.0 * blocks["a22"] * t2 * t)
        - (cb * dl).sum(-1)
        - (Lb * blocks["be"][:, :, None, :]).sum(-1)
        + t * (Lb * blocks["c1"]).sum(-1)
        + t2 * (Lb * blocks["c2"]).sum(-1)
        + (LA * dl).sum(-1)
    )
    info = (
        blocks["a11"]
        + 4.0 * t * blocks["a12"]
        + 4.0 * t2 * blocks["a22"]
        - 2.0 * (Lb * cb).sum(-1)
        + (LA * Lb).sum(-1)
    )
    num = (g * g).sum(axis=1)
    den = info.sum(axis=1)
    tiny = 1e-12 * (blocks["a11"].sum(axis=1) + 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > tiny, num / np.maximum(den, tiny), np.where(num > 0, np.inf, 1.0))
    # few informative blocks estimate the variance poorly: take the upper 90 % bound of a
    # chi-square with that many degrees of freedom (m / chi2_0.1(m): 63 for one block, 2.0
    # for ten, 1.3 for fifty), so a short transient cannot make the belief sharp at once
    m = (info > 0.01 * info.max(axis=1, keepdims=True)).sum(axis=1)
    r = r * CHI2_UPPER[np.clip(m, 1, CHI2_UPPER.size - 1)]
    return np.maximum(np.nan_to_num(r, nan=1.0, posinf=1e12), 1.0)


CHI2_UPPER = np.concatenate([[1.0], np.arange(1, 4097) / chi2.ppf(0.1, np.arange(1, 4097))])
