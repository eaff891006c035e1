"""Sample-by-sample batched stepping of many NHMS plants (the engine behind the envs).

Same compiled integrator, tolerances and fault schedules as :func:`nhms_env.simulate`: a plant
stepped here with the commands of a simulated run reproduces that run's states exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import _integrator as _ig
from . import _threads
from ._runner import ATOL, RTOL, SimulationError, raise_failure
from ._schedule import (
    I_SUPPLY,
    I_VALVE,
    check_faults,
    compile_schedule,
    effective_value,
    gain_and_bias,
    identity_row,
)
from ._sim_inputs import SUPPLY_LIMIT, VALVE_LIMIT, check_initial_state, check_params, rest_state
from ._validate import positive_integer, real_array
from .faults import Fault
from .params import PARAMETER_NAMES, NHMSParameters

__all__ = ["NHMSStepper"]

#: Horizon over which a plant's fault schedule is compiled, s.
HORIZON = 1e7


class NHMSStepper:
    """``n`` independent NHMS plants advanced one sample at a time, all at once.

    Parameters
    ----------
    n : int
        Number of plants.
    dt : float
        Sample interval, s.

    Notes
    -----
    Call :meth:`configure` for each plant (parameters, faults, initial state), then
    :meth:`step` with one valve command [m] and one supply command [bar] per plant. ``state``
    is the (n, 4) array ``(y [m], ydot [m/s], pL [bar], z [m])`` at sample ``k``.
    """

    def __init__(self, n: int, dt: float = 1e-3) -> None:
        positive_integer("n", n, "a positive integer number of plants")
        if not (isinstance(dt, int | float) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        self.n = int(n)
        self.dt = float(dt)
        self.state = np.zeros((self.n, 4))
        self.k = np.zeros(self.n, dtype=np.int64)
        self.P = np.tile(NHMSParameters().as_array(), (self.n, 1))
        self.params: list[NHMSParameters] = [NHMSParameters()] * self.n
        self.faults: list[tuple[Fault, ...]] = [()] * self.n
        self._seg_t = np.full((self.n, 1), np.inf)
        self._seg_t[:, 0] = 0.0
        self._seg_v = np.tile(identity_row(), (self.n, 1, 1))
        self._nseg = np.ones(self.n, dtype=np.int64)
        self._jseg = np.zeros(self.n, dtype=np.int64)
        self._h = np.full(self.n, self.dt)
        self._status = np.zeros(self.n, dtype=np.int64)
        self._fail_t = np.zeros(self.n)

    def configure(
        self,
        i: int,
        *,
        params: NHMSParameters | None = None,
        faults: Sequence[Fault] = (),
        valve: float = 0.0,
        supply: float = 80.0,
        initial_state: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """(Re)start plant ``i`` at sample 0.

        ``valve`` [m] and ``supply`` [bar] define the default initial state: the rest
        equilibrium of those commands (with the faults active at t = 0).
        """
        prm = check_params(params)
        x0 = check_initial_state(initial_state)
        fl = check_faults(faults)
        seg_t, seg_v = compile_schedule(fl, self.dt, HORIZON, prm)
        m = seg_t.size
        if m > self._seg_t.shape[1]:
            grow = m - self._seg_t.shape[1]
            self._seg_t = np.pad(self._seg_t, ((0, 0), (0, grow)), constant_values=np.inf)
            self._seg_v = np.pad(self._seg_v, ((0, 0), (0, grow), (0, 0)))
        self._seg_t[i, :] = np.inf
        self._seg_t[i, :m] = seg_t
        self._seg_v[i, :m] = seg_v
        self._nseg[i] = m
        self._jseg[i] = 0
        self._h[i] = self.dt
        self.k[i] = 0
        self.P[i] = prm.as_array()
        self.params[i] = prm
        self.faults[i] = fl
        self.state[i] = rest_state(x0, float(valve), float(supply), prm, seg_v[0])

    def load(
        self,
        rows: np.ndarray,
        P: np.ndarray,
        seg_t: np.ndarray,
        seg_v: np.ndarray,
        nseg: np.ndarray,
        state: np.ndarray,
        params: Sequence[NHMSParameters],
        faults: Sequence[tuple[Fault, ...]],
        *,
        k: np.ndarray | None = None,
        h: np.ndarray | None = None,
        jseg: np.ndarray | None = None,
    ) -> None:
        """Set plants ``rows`` from tables their caller compiled and validated itself (the
        bulk form of :meth:`configure`, for many similar plants: a model bank).

        ``P`` (m, parameters) is each plant's ``params.as_array()``, ``seg_t`` (m, S) and
        ``seg_v`` (m, S, columns) its schedule as ``compile_schedule`` gives it (``inf`` /
        any row beyond ``nseg`` (m,) segments), ``state`` (m, 4) its state at sample ``k``
        (default 0), ``h`` the integrator's step guess (default ``dt``) and ``jseg`` the
        current segment (default 0); ``params`` and ``faults`` are kept for reference. No
        check is made: a row set from tables that :meth:`configure` would not produce
        integrates whatever they say.
        """
        rows = np.asarray(rows, dtype=np.int64)
        width = seg_t.shape[1]
        if width > self._seg_t.shape[1]:
            grow = width - self._seg_t.shape[1]
            self._seg_t = np.pad(self._seg_t, ((0, 0), (0, grow)), constant_values=np.inf)
            self._seg_v = np.pad(self._seg_v, ((0, 0), (0, grow), (0, 0)))
        self._seg_t[rows] = np.inf
        self._seg_t[rows, :width] = seg_t
        self._seg_v[rows, :width] = seg_v
        self._nseg[rows] = nseg
        self.P[rows] = P
        self.state[rows] = state
        self.k[rows] = 0 if k is None else k
        self._h[rows] = self.dt if h is None else h
        self._jseg[rows] = 0 if jseg is None else jseg
        for j, r in enumerate(rows.tolist()):
            self.params[r] = params[j]
            self.faults[r] = faults[j]

    def schedule(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Plant ``i``'s compiled fault schedule: segment start times [s] and segment rows."""
        m = int(self._nseg[i])
        return self._seg_t[i, :m].copy(), self._seg_v[i, :m].copy()

    @property
    def t(self) -> np.ndarray:
        """Current time of each plant, s."""
        return np.asarray(self.k * self.dt)

    def step(self, valve: np.ndarray, supply: np.ndarray, *, check: bool = True) -> np.ndarray:
        """Advance every plant by one sample under held commands; returns the new states.

        Parameters
        ----------
        valve : array_like, shape (n,)
            Valve opening commands, m.
        supply : array_like, shape (n,)
            Supply pressure commands, bar.

        check : bool
            Validate the commands (default). ``False`` is for a caller that already holds
            them as contiguous float64 arrays (n,) of valid commands (a model bank driven by
            a plant's applied, already checked commands); invalid ones are then not caught.

        Raises
        ------
        SimulationError
            If a plant's state diverges (names the plant, the time and the state).
        """
        if check:
            u1 = self._command("valve", valve, VALVE_LIMIT, -VALVE_LIMIT, "m")
            u2 = self._command("supply", supply, SUPPLY_LIMIT, 0.0, "bar")
        else:
            u1, u2 = valve, supply
        # A failing plant must not leave the others advanced with k unchanged: keep a copy.
        saved = (self.state.copy(), self._jseg.copy(), self._h.copy())
        _threads.launch(
            _ig.step_kernel,
            _ig.step_kernel_serial,
            self.n,
            self.state,
            self.k,
            u1,
            u2,
            self.P,
            self._seg_t,
            self._seg_v,
            self._nseg,
            self._jseg,
            self._h,
            self.dt,
            self.dt,
            RTOL,
            ATOL,
            self._status,
            self._fail_t,
        )
        if self._status.any():
            r = int(np.flatnonzero(self._status)[0])
            failed = self.state[r].copy()
            self.state[:], self._jseg[:], self._h[:] = saved
            raise_failure(int(self._status[r]), float(self._fail_t[r]), failed, r)
        self.k += 1
        return self.state

    def _command(self, name: str, value: object, hi: float, lo: float, unit: str) -> np.ndarray:
        u = np.ascontiguousarray(real_array(name, value, unit))
        if u.size != self.n:
            raise ValueError(f"{name} must hold one command per plant ({self.n}), got {u.size}")
        u = u.reshape(self.n)
        bad = ~(np.isfinite(u) & (u >= lo) & (u <= hi))
        if bad.any():
            i = int(np.argmax(bad))
            hint = " (x_v is in metres, not millimetres)" if name == "valve" else ""
            raise ValueError(
                f"{name} commands must be finite and in [{lo:g}, {hi:g}] {unit}{hint}; "
                f"plant {i} got {u[i]}"
            )
        return u

    def effective(self) -> dict[str, np.ndarray]:
        """Fault-modified quantities at the current sample of each plant.

        Keys: every parameter name of :class:`NHMSParameters` (its effective value, e.g.
        ``cL`` in cm^3/s/bar, ``Fc``, ``Fs`` in N, ``sigma2`` in N s/m), ``valve_gain``,
        ``valve_bias`` (m), ``supply_gain``, ``supply_bias`` (bar).
        """
        t = self.t
        out: dict[str, np.ndarray] = {n: np.empty(self.n) for n in PARAMETER_NAMES}
        gains = {name: (np.empty(self.n), np.empty(self.n)) for name in ("valve", "supply")}
        for i in range(self.n):
            m = self._nseg[i]
            j = int(np.searchsorted(self._seg_t[i, :m], t[i], side="right") - 1)
            sv, tau = self._seg_v[i, j], float(t[i] - self._seg_t[i, j])
            for c, name in enumerate(PARAMETER_NAMES):
                out[name][i] = effective_value(self.P[i, c], sv, c, tau)
            for name, c in (("valve", I_VALVE), ("supply", I_SUPPLY)):
                # the applied input is gain * command + bias
                gains[name][0][i], gains[name][1][i] = gain_and_bias(sv, c, tau)
        for name, (g, b) in gains.items():
            out[f"{name}_gain"], out[f"{name}_bias"] = g, b
        return out


# Re-exported so that env code can catch integration failures without importing simulator.
__all__ += ["SimulationError"]
