"""Reference solution of the NHMS by scipy's ``solve_ivp`` (slow; for accuracy checks)."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._runner import SimulationError
from ._schedule import effective_inputs, effective_params
from ._sim_inputs import InputLike, prepare
from .faults import Fault
from .params import NHMSParameters

__all__ = ["simulate_reference"]


def simulate_reference(
    duration: float,
    *,
    dt: float = 1e-3,
    valve: InputLike,
    supply: InputLike = 80.0,
    faults: Sequence[Fault] = (),
    params: NHMSParameters | None = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
    method: str = "Radau",
    rtol: float = 1e-9,
    atol: float | np.ndarray | None = None,
) -> np.ndarray:
    """Noise-free reference states from :func:`scipy.integrate.solve_ivp`, (4, n).

    Integrates piecewise between every sample instant (inputs are held per sample) and every
    fault event, with the same model and fault schedule as :func:`simulate`. Slow; for
    accuracy checks.
    """
    from scipy.integrate import solve_ivp

    from .model import I_CL, I_FC, I_FS, I_S2, rhs_kernel

    prep = prepare(
        duration, dt, valve, supply, faults, params, initial_state, what="simulate_reference"
    )
    h, n = float(dt), prep.t.size
    P = prep.params.as_array()
    at = np.array([1e-12, 1e-11, 1e-9, 1e-12]) if atol is None else atol
    out = np.empty((4, n))
    x = prep.x0.copy()
    out[:, 0] = x
    seg_t, seg_v = prep.seg_t, prep.seg_v
    buf = np.empty(4)
    Pe = np.empty_like(P)
    t = prep.t
    # Pieces with constant inputs and one fault segment: input changes and events cut them.
    change = np.flatnonzero((np.diff(prep.u1) != 0) | (np.diff(prep.u2) != 0)) + 1
    cuts = np.unique(
        np.concatenate([[0.0], t[change], seg_t[(seg_t > 0) & (seg_t < t[-1])], [t[-1]]])
    )
    for a, b in itertools.pairwise(cuts):
        k = round(a / h) if abs(a / h - round(a / h)) < 1e-9 else int(a // h)
        j = int(np.searchsorted(seg_t, a, side="right") - 1)
        sv, ts, u1k, u2k = seg_v[j], seg_t[j], float(prep.u1[k]), float(prep.u2[k])

        def f(
            tt: float,
            xx: np.ndarray,
            sv: np.ndarray = sv,
            ts: float = ts,
            u1k: float = u1k,
            u2k: float = u2k,
        ) -> np.ndarray:
            effective_params(P, sv, tt - ts, Pe)
            xv, p = effective_inputs(u1k, u2k, sv, tt - ts)
            rhs_kernel(xx, xv, p, Pe, Pe[I_CL], Pe[I_FC], Pe[I_FS], Pe[I_S2], buf)
            return buf.copy()

        sel = np.flatnonzero((t > a) & (t <= b))
        sol = solve_ivp(f, (a, b), x, method=method, rtol=rtol, atol=at, t_eval=t[sel])
        if not sol.success:
            raise SimulationError(f"reference {method} failed at t = {a:.9g} s: {sol.message}")
        out[:, sel] = sol.y
        x = (
            sol.y[:, -1]
            if sel.size and t[sel[-1]] == b
            else _end_state(sol, f, a, b, x, method, rtol, at)
        )
    return out


def _end_state(
    sol: Any,
    f: Callable[..., np.ndarray],
    a: float,
    b: float,
    x: np.ndarray,
    method: str,
    rtol: float,
    atol: Any,
) -> np.ndarray:
    """State at ``b`` when ``b`` is not a sample instant (a fault event between samples)."""
    from scipy.integrate import solve_ivp

    s = solve_ivp(f, (a, b), x, method=method, rtol=rtol, atol=atol)
    return np.asarray(s.y[:, -1])
