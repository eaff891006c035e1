"""Re-linearisation of the isolator's bank: re-centre, re-place the fault copies, replay.

Called by :class:`~nhms_env.envs.batch_isolator.BatchFaultIsolator` at a detection, at the
re-centring samples before one and at the signature re-linearisation samples after one. The
replay re-runs every copy from sample 0 under the stored commands, so the sums are rebuilt
exactly as if the bank had been there from the start.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _evidence as ev
from . import _iso_step_kernels as sk
from ._bank import SIMULATED, ModelBank
from .fault_sampler import FAULT_KINDS

__all__ = ["RebuildState", "copy_thetas", "no_fault_centre", "rebuild"]


@dataclass(frozen=True)
class RebuildState:
    """The isolator's arrays a rebuild reads and writes (passed explicitly; the arrays are
    the isolator's own, updated in place).

    ``w`` (n, 2) inverse noise variances, ``w0`` the nominal ones, ``noise_variance`` (n, 2)
    the current estimates and ``dn`` (n,) the number of differences behind them; ``hist``
    the per-sample history (``y``, ``u``, ``N``, ``c``); ``p0_inv`` the nuisance prior
    precision; ``theta_hat`` (n, V) the magnitude estimates on ``grids``; ``detected``,
    ``onset_step``, ``n_samples`` per episode; ``sums``, ``blocks`` (of ``block`` samples)
    and ``prev`` (the lag state e, N, S1, S2) the running statistics; ``threads`` the numba
    thread setting of the replay.
    """

    bank: ModelBank
    w: np.ndarray
    w0: np.ndarray
    noise_variance: np.ndarray
    dn: np.ndarray
    hist: dict[str, np.ndarray]
    p0_inv: np.ndarray
    theta_hat: np.ndarray
    grids: list[np.ndarray]
    detected: np.ndarray
    onset_step: np.ndarray
    n_samples: np.ndarray
    sums: ev.Sums
    blocks: dict[str, np.ndarray]
    prev: list[np.ndarray]
    block: int
    threads: AbstractContextManager[Any]


_NK = len(FAULT_KINDS)
#: index of each FAULT_KINDS entry among the simulated kinds (-1: a sensor bias) and the
#: channel of a sensor bias (-1: simulated), the layout of the compiled signatures
SIM_INDEX = np.array([SIMULATED.index(k) if k in SIMULATED else -1 for k in FAULT_KINDS])
SENSOR_CHANNEL = np.array(
    [{"position_sensor": 0, "pressure_sensor": 1}.get(k, -1) for k in FAULT_KINDS]
)


def no_fault_centre(st: RebuildState, b: int, centre: np.ndarray, k0: int) -> np.ndarray:
    """Episode b's new nuisance centre: the no-fault posterior mean from samples 0..k0-1,
    clipped to +-3 prior sds."""
    if not st.bank.D or k0 <= 0:
        return centre
    w = st.w[b]
    Nh = st.hist["N"][b, :k0]
    eh = st.hist["y"][b, :k0] - st.hist["c"][b, :k0]
    A = np.einsum("kic,kjc->ij", Nh * w, Nh)
    be = np.einsum("kic,kc->i", Nh * w, eh)
    m = -centre
    d = m + np.linalg.solve(A + st.p0_inv, be - A @ m)
    lim = 3.0 * st.bank.prior_sd
    return np.asarray(np.clip(centre + d, -lim, lim))


def copy_thetas(st: RebuildState, b: int) -> np.ndarray:
    """Fault parameters of episode b's copies (2, K, 2): after a detection, 0.85 and 1.15
    times each kind's current estimate (re-linearisation of the signature about it), unless
    the estimate is near nominal; before, the prior range's ends."""
    theta0 = st.bank.theta0
    out = theta0[None].repeat(2, axis=0)
    if not st.detected[b]:
        return out
    for j, kind in enumerate(SIMULATED):
        v = FAULT_KINDS.index(kind)
        g = st.grids[v]
        for model in (0, 1):
            t = float(np.clip(st.theta_hat[b, model * _NK + v], g[0], g[-1]))
            if abs(t) >= 0.25 * np.abs(theta0[j]).min():
                out[model, j] = (0.85 * t, 1.15 * t)
    return out


def rebuild(st: RebuildState, idx: np.ndarray) -> None:
    """Re-centre the bank of episodes ``idx`` on the no-fault nuisance estimate (from the
    samples before the estimated onset, or all while undetected), place the fault copies
    (:func:`copy_thetas`), update the noise weights, replay, and re-sum their history."""
    bank = st.bank
    ok = st.dn[idx] >= 20
    st.w[idx[ok]] = 1.0 / np.maximum(st.noise_variance[idx[ok]], 0.25 / st.w0)
    onsets = np.where(st.detected[idx], st.onset_step[idx], 1)
    centres = np.stack(
        [
            no_fault_centre(
                st,
                int(b),
                bank.centre[b].copy(),
                int(st.onset_step[b]) if st.detected[b] else int(st.n_samples[b]),
            )
            for b in idx
        ]
    )
    thetas = np.stack([copy_thetas(st, int(b)) for b in idx])
    n = int(st.n_samples[idx].max())
    with st.threads:
        Y = bank.replay(idx, centres, onsets, thetas, st.hist["u"][idx], n)
    for i, b in enumerate(idx):
        _resum(st, int(b), Y[:, i : i + 1], onsets[i : i + 1], thetas[i : i + 1])


def _resum(st: RebuildState, b: int, Y: np.ndarray, onset: np.ndarray, theta: np.ndarray) -> None:
    """Episode b's sums, block sums, centre/sensitivity history and lag state from replayed
    copy outputs ``Y`` (samples, 1, R, 2), in one compiled call (:func:`_iso_step_kernels.
    resum`: the per-sample kernels from zero, as if the bank had been there all along)."""
    nb = int(st.n_samples[b])
    s, bl = st.sums, st.blocks
    pe, pN, p1, p2 = st.prev
    sk.resum(
        b, np.ascontiguousarray(Y[:nb, 0]), st.hist["y"][b, :nb], st.w[b : b + 1],
        st.bank.steps, theta, int(onset[0]), SIM_INDEX, SENSOR_CHANNEL, st.block,
        st.hist["c"], st.hist["N"], pe, pN, p1, p2,
        s.E, s.be, s.A, s.b1, s.b2, s.a11, s.a12, s.a22, s.c1, s.c2, s.Lee, s.Le1, s.Le2,
        s.L11, s.L12, s.L22, s.LeS, s.LSS, s.LS1, s.LS2, bl["be"], bl["A"], bl["b1"],
        bl["b2"], bl["a11"], bl["a12"], bl["a22"], bl["c1"], bl["c2"],
    )  # fmt: skip
