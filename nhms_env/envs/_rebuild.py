"""Re-linearisation of the isolator's bank: re-centre, re-place the fault copies, replay.

Called by :class:`~nhms_env.envs.batch_isolator.BatchFaultIsolator` at a detection, at the
re-centring samples before one and at the signature re-linearisation samples after one. The
replay re-runs every copy from sample 0 under the stored commands, so the sums are rebuilt
exactly as if the bank had been there from the start.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import _evidence as ev
from ._bank import SIMULATED
from .fault_sampler import FAULT_KINDS

if TYPE_CHECKING:
    from .batch_isolator import BatchFaultIsolator

__all__ = ["copy_thetas", "no_fault_centre", "rebuild"]

_NK = len(FAULT_KINDS)


def no_fault_centre(iso: BatchFaultIsolator, b: int, centre: np.ndarray, k0: int) -> np.ndarray:
    """Episode b's new nuisance centre: the no-fault posterior mean from samples 0..k0-1,
    clipped to +-3 prior sds."""
    if not iso.D or k0 <= 0:
        return centre
    w = iso._w[b]
    Nh = iso._h["N"][b, :k0]
    eh = iso._h["y"][b, :k0] - iso._h["c"][b, :k0]
    A = np.einsum("kic,kjc->ij", Nh * w, Nh)
    be = np.einsum("kic,kc->i", Nh * w, eh)
    m = -centre
    d = m + np.linalg.solve(A + iso._p0_inv, be - A @ m)
    lim = 3.0 * iso.bank.prior_sd
    return np.asarray(np.clip(centre + d, -lim, lim))


def copy_thetas(iso: BatchFaultIsolator, b: int) -> np.ndarray:
    """Fault parameters of episode b's copies (2, K, 2): after a detection, 0.85 and 1.15
    times each kind's current estimate (re-linearisation of the signature about it), unless
    the estimate is near nominal; before, the prior range's ends."""
    theta0 = iso.bank.theta0
    out = theta0[None].repeat(2, axis=0)
    if not iso.detected[b]:
        return out
    for j, kind in enumerate(SIMULATED):
        v = FAULT_KINDS.index(kind)
        g = iso._grids[v]
        for model in (0, 1):
            t = float(np.clip(iso.theta_hat[b, model * _NK + v], g[0], g[-1]))
            if abs(t) >= 0.25 * np.abs(theta0[j]).min():
                out[model, j] = (0.85 * t, 1.15 * t)
    return out


def rebuild(iso: BatchFaultIsolator, idx: np.ndarray) -> None:
    """Re-centre the bank of episodes ``idx`` on the no-fault nuisance estimate (from the
    samples before the estimated onset, or all while undetected), place the fault copies
    (:func:`copy_thetas`), update the noise weights, replay, and re-sum their history."""
    bank = iso.bank
    ok = iso._dn[idx] >= 20
    iso._w[idx[ok]] = 1.0 / np.maximum(iso.noise_variance[idx[ok]], 0.25 / iso._w0)
    onsets = np.where(iso.detected[idx], iso.onset_step[idx], 1)
    centres = np.stack(
        [
            no_fault_centre(
                iso,
                int(b),
                bank.centre[b].copy(),
                int(iso.onset_step[b]) if iso.detected[b] else int(iso.n_samples[b]),
            )
            for b in idx
        ]
    )
    thetas = np.stack([copy_thetas(iso, int(b)) for b in idx])
    n = int(iso.n_samples[idx].max())
    with iso._threads:
        Y = bank.replay(idx, centres, onsets, thetas, iso._h["u"][idx], n)
    for i, b in enumerate(idx):
        _resum(iso, int(b), Y[:, i : i + 1], onsets[i : i + 1], thetas[i : i + 1])


def _resum(
    iso: BatchFaultIsolator, b: int, Y: np.ndarray, onset: np.ndarray, theta: np.ndarray
) -> None:
    """Episode b's sums, block sums, centre/sensitivity history and lag state from replayed
    copy outputs ``Y`` (samples, 1, R, 2)."""
    w = iso._w[b : b + 1]
    nb = int(iso.n_samples[b])
    c, N, S1, S2 = iso.bank.signatures(Y[:nb], np.arange(nb)[:, None], onset, theta)
    e = iso._h["y"][b : b + 1, :nb].transpose(1, 0, 2) - c
    per = ev.increments(w, e, N, S1, S2, None)
    lag = ev.increments(
        w, e[1:], N[1:], S1[1:], S2[1:], (e[:-1], N[:-1], S1[:-1], S2[:-1]), time_axis=True
    )
    tot = {key: per[key].sum(axis=0) for key in per}
    for key in ev.LAG_KEYS:
        tot[key] = lag[key]
    iso.sums.set_rows(tot, np.array([b]))
    starts = np.arange(0, nb, iso.block)
    for key, arr in iso._blocks.items():
        arr[b] = 0.0
        arr[b, : starts.size] = np.add.reduceat(per[key][:, 0], starts, axis=0)
    iso._h["N"][b, :nb] = N[:, 0]
    iso._h["c"][b, :nb] = c[:, 0]
    for arr, new in zip(iso._prev, (e, N, S1, S2), strict=True):
        arr[b] = new[-1, 0]
