"""The isolator's model bank: copies of the nominal plant for a batch of episodes.

Per episode the bank holds ``R = 1 + D + 4 K`` plant copies, all driven by the commands
applied to the real plant:

* row 0, the *centre*: the nominal model with its uncertain parameters at the current
  nuisance centre (log-factors ``centre``), no fault;
* rows 1..D: the centre with one nuisance log-factor moved by ``step_j`` (finite-difference
  sensitivities of the outputs to the nuisance);
* K simulated fault kinds x (low, high) magnitude x two onset models: the fault present
  before the episode (the plant at its faulty equilibrium, "start"), and the fault switching
  on at the estimated onset from the fault-free equilibrium ("onset"; before a detection its
  onset lies beyond any episode, so these rows equal the centre).

:meth:`ModelBank.replay` re-runs chosen episodes from sample 0 with a new centre and onset
(from the stored command history) and returns every sample's outputs, so the isolator can
rebuild its sums after a detection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .._runner import ATOL, RTOL, raise_failure
from .._schedule import (
    check_row,
    compile_schedule,
    effective_inputs,
    effective_params,
    identity_row,
    snap,
)
from .._threads import launch
from ..faults import BUILTIN_FAULTS, MEASUREMENTS, Fault
from ..model import I_A, I_CL, I_K, flow_gain, steady_pressure
from ..params import PARAMETER_NAMES, NHMSParameters
from ..stepper import HORIZON, NHMSStepper
from ._replay_kernels import replay as _replay
from ._replay_kernels import replay_parallel as _replay_parallel
from .fault_sampler import FAULT_KINDS, make_fault

__all__ = ["NUISANCE_NAMES", "SIMULATED", "ModelBank"]

#: Fault kinds whose signature needs simulated copies: those acting on the dynamics (the
#: sensor biases, on a measurement, are exact).
SIMULATED: tuple[str, ...] = tuple(
    k.name for k in BUILTIN_FAULTS if not set(k.targets) <= set(MEASUREMENTS)
)
#: Nominal value of each kind's magnitude (theta = magnitude - nominal): 1 for a kind that
#: scales, 0 (left out) for one that adds.
NOMINAL: dict[str, float] = {k.name: 1.0 for k in BUILTIN_FAULTS if k.mode == "scale"}
#: Plant parameters the isolator can treat as nuisance ("flow_gain" scales Cd).
NUISANCE_NAMES: tuple[str, ...] = ("cL", "flow_gain", "beta")
#: Far-future onset of the onset-model rows before a detection, s.
_NEVER = 1e6
# Index of each FAULT_KINDS entry among the simulated kinds (-1: sensor bias).
_SIM_INDEX = [SIMULATED.index(k) if k in SIMULATED else -1 for k in FAULT_KINDS]
_SENSOR_CHANNEL = {
    k.name: MEASUREMENTS.index(k.targets[0])
    for k in BUILTIN_FAULTS
    if set(k.targets) <= set(MEASUREMENTS)
}


def _field(name: str) -> str:
    return "Cd" if name == "flow_gain" else name


class ModelBank:
    """``n`` episodes' plant copies (see the module docstring).

    Parameters
    ----------
    n : int
        Episodes.
    params : NHMSParameters
        The nominal model.
    dt : float
        Sample interval, s.
    valve, supply : float
        Operating point, m and bar (the copies' rest equilibria).
    nuisance : mapping name -> float
        Prior standard deviation of each nuisance log-factor (names of
        :data:`NUISANCE_NAMES`); zero entries are dropped.
    magnitudes : mapping kind -> (low, high)
        The two magnitudes of each simulated kind's copies.
    """

    def __init__(
        self,
        n: int,
        params: NHMSParameters,
        dt: float,
        valve: float,
        supply: float,
        nuisance: Mapping[str, float],
        magnitudes: Mapping[str, tuple[float, float]],
    ) -> None:
        self.n = n
        self.params = params
        self.dt = dt
        self.valve = valve
        self.supply = supply
        self.names = tuple(k for k in NUISANCE_NAMES if nuisance.get(k, 0.0) > 0.0)
        self.prior_sd = np.array([nuisance[k] for k in self.names])
        self.steps = 0.5 * self.prior_sd  # finite-difference step in log-factor
        self.D = len(self.names)
        self.K = len(SIMULATED)
        self.R = 1 + self.D + 4 * self.K
        #: default fault parameters of the (low, high) copies of each simulated kind (K, 2)
        self.theta0 = np.array(
            [[magnitudes[k][c] - NOMINAL.get(k, 0.0) for c in (0, 1)] for k in SIMULATED]
        )
        #: per episode and onset model (predating, onset): the copies' fault parameters
        self.theta = np.tile(self.theta0, (n, 2, 1, 1))
        self.stepper = NHMSStepper(n * self.R, dt)
        self.centre = np.zeros((n, self.D))
        self.onset = np.full(n, -1, dtype=np.int64)  # sample index of the onset model, -1 none
        self._cache: dict[tuple[float, ...], NHMSParameters] = {}
        self._identity = identity_row()
        self._n_params = params.as_array().size
        self._nominal_values = params.as_array()
        self._values: dict[tuple[float, ...], np.ndarray] = {}
        self._rest_cache: dict[tuple[bytes, bytes], np.ndarray] = {}
        self._fault_cache: dict[tuple[int, float, float], tuple[Fault, ...]] = {}
        self._checked: set[tuple[int, float, bytes]] = set()
        self._templates, self._cells, self._touched = [], [], []
        for j, kind in enumerate(SIMULATED):
            t, cells = self._template(kind, self.theta0[j] + NOMINAL.get(kind, 0.0))
            self._templates.append(t)
            self._cells.append(cells)
            # parameters (not inputs) whose cells the kind sets: what check_row reads
            c = np.zeros(0, dtype=np.int64) if cells is None else cells
            self._touched.append(np.unique(c[c < 4 * self._n_params] // 4))

    def _template(self, kind: str, mags: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Kind's one-segment schedule row and the cells that hold its magnitude (None: the
        kind's schedule is not one segment whose changed cells equal the magnitude, e.g. a
        ramp; such a kind is compiled per copy)."""
        rows = []
        for mag in mags:
            st, sv = compile_schedule(
                (make_fault(kind, float(mag), 0.0),), self.dt, HORIZON, self.params
            )
            if st.size != 1:
                return self._identity, None
            rows.append(sv[0])
        if np.any(rows[0][1 : 4 * (self._n_params + 2) : 2] != 0.0):
            return self._identity, None  # a slope: the check would depend on the time
        cells = np.flatnonzero(rows[0] != self._identity)
        for mag, row in zip(mags, rows, strict=True):
            test = rows[0].copy()
            test[cells] = mag
            if cells.size == 0 or not np.array_equal(test, row):
                return self._identity, None
        return rows[0], cells

    # ---------------------------------------------------------------- layout
    def _params_at(self, logf: np.ndarray) -> NHMSParameters:
        key = tuple(float(v) for v in logf)
        p = self._cache.get(key)
        if p is None:
            ch = {
                _field(k): getattr(self.params, _field(k)) * math.exp(v)
                for k, v in zip(self.names, key, strict=True)
                if v != 0.0
            }
            p = self.params.replace(**ch) if ch else self.params
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[key] = p
        return p

    def _values_at(self, logf: np.ndarray) -> np.ndarray:
        """``_params_at(logf).as_array()``, without building the object: the same products of
        the same floats, so the same values."""
        key = tuple(float(v) for v in logf)
        pv = self._values.get(key)
        if pv is None:
            pv = self._nominal_values.copy()
            for k, v in zip(self.names, key, strict=True):
                f = _field(k)
                if v != 0.0:
                    pv[PARAMETER_NAMES.index(f)] = getattr(self.params, f) * math.exp(v)
            if len(self._values) > 4096:
                self._values.clear()
            self._values[key] = pv
        return pv

    def row_specs(
        self, centre: np.ndarray, onset: int, theta: np.ndarray
    ) -> list[tuple[NHMSParameters, tuple]]:
        """(params, faults) of the R rows of one episode with this centre, onset and copy
        parameters ``theta`` (2, K, 2)."""
        pc = self._params_at(centre)
        specs: list[tuple[NHMSParameters, tuple[Fault, ...]]] = [(pc, ())]
        for j in range(self.D):
            c = centre.copy()
            c[j] += self.steps[j]
            specs.append((self._params_at(c), ()))
        t_on = _NEVER if onset < 0 else onset * self.dt
        for model, start in enumerate((0.0, t_on)):
            for j, kind in enumerate(SIMULATED):
                for end in (0, 1):
                    m = float(theta[model, j, end]) + NOMINAL.get(kind, 0.0)
                    specs.append((pc, (make_fault(kind, m, start),)))
        return specs

    def configure(self, b: int, centre: np.ndarray, onset: int) -> None:
        """(Re)start episode ``b``'s rows at sample 0 with this centre and onset model and
        the default copy parameters."""
        self.configure_many(np.array([b]), centre[None], np.array([onset]))

    def configure_many(self, idx: np.ndarray, centres: np.ndarray, onsets: np.ndarray) -> None:
        """:meth:`configure` of the episodes ``idx`` (centres (len, D), onsets (len,)) in one
        table build and one load."""
        idx = np.asarray(idx, dtype=np.int64)
        if idx.size == 0:
            return
        self.centre[idx] = centres
        self.onset[idx] = onsets
        self.theta[idx] = self.theta0
        thetas = np.broadcast_to(self.theta0, (idx.size, 2, *self.theta0.shape))
        t = self.arrays(centres, onsets, thetas)
        rows = (idx[:, None] * self.R + np.arange(self.R)).ravel()
        self.stepper.load(rows, *t, *self._references(rows.size))

    def _references(self, m: int) -> tuple[list[NHMSParameters], list[tuple[Fault, ...]]]:
        # the stepper's per-row objects are for reference only: the bank's rows hold the
        # nominal ones (a row's own are row_specs of its episode's centre, onset and theta;
        # building them at every re-linearisation was a third of its Python time)
        return [self.params] * m, [()] * m

    def arrays(
        self,
        centres: Sequence[np.ndarray] | np.ndarray,
        onsets: Sequence[int] | np.ndarray,
        thetas: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The stepper's arrays of the rows of episodes with these centres, onsets and copy
        parameters (len, 2, K, 2): ``P``, ``seg_t``, ``seg_v``, ``nseg``, ``state``.

        The same arrays as ``NHMSStepper.configure`` with :meth:`row_specs` (tested equal),
        without compiling a schedule per row: a fault row is its kind's template row
        (compiled once) with the magnitude cells set to the copy's magnitude, checked by the
        schedule's own validation; the parameter values are computed as the parameter
        objects would hold them, without building the objects; rest states are cached by
        (parameters, first segment).
        """
        m, R = len(centres), self.R
        P = np.empty((m * R, self._n_params))
        seg_t = np.full((m * R, 2), np.inf)
        seg_t[:, 0] = 0.0
        seg_v = np.tile(self._identity, (m * R, 2, 1))
        nseg = np.ones(m * R, dtype=np.int64)
        state = np.empty((m * R, 4))
        for i in range(m):
            centre = np.asarray(centres[i], dtype=np.float64)
            onset = int(onsets[i])
            plain = [self._values_at(centre)]
            for j in range(self.D):
                c = centre.copy()
                c[j] += self.steps[j]
                plain.append(self._values_at(c))
            base = i * R
            for r, pv in enumerate(plain):
                P[base + r] = pv
                state[base + r] = self._rest(pv, self._identity)
            pcv = plain[0]
            x_c = state[base]
            t_on = _NEVER if onset < 0 else onset * self.dt
            r = base + len(plain)
            for model, start in enumerate((0.0, t_on)):
                t1 = snap(start, self.dt)
                for j, kind in enumerate(SIMULATED):
                    cells = self._cells[j]
                    for end in (0, 1):
                        mag = float(thetas[i][model, j, end]) + NOMINAL.get(kind, 0.0)
                        P[r] = pcv
                        seg = 0 if t1 == 0.0 else 1
                        if (
                            cells is None
                            or mag == NOMINAL.get(kind, 0.0)
                            or not (t1 == 0.0 or 0.0 < t1 < HORIZON)
                        ):
                            fl = self._fault(j, kind, mag, start)
                            pc = self._params_at(centre)
                            st, sv = compile_schedule(fl, self.dt, HORIZON, pc)
                            if st.size > seg_t.shape[1]:  # a kind with more segments
                                grow = st.size - seg_t.shape[1]
                                seg_t = np.pad(seg_t, ((0, 0), (0, grow)), constant_values=np.inf)
                                seg_v = np.concatenate(
                                    [seg_v, np.tile(self._identity, (m * R, grow, 1))], axis=1
                                )
                            seg_t[r, : st.size] = st
                            seg_v[r, : st.size] = sv
                            nseg[r] = st.size
                            state[r] = self._rest(pcv, sv[0])
                        else:
                            row = seg_v[r, seg]
                            row[:] = self._templates[j]
                            row[cells] = mag
                            self._check(j, mag, row, centre, pcv, t1)
                            if seg:
                                seg_t[r, 1] = t1
                                nseg[r] = 2
                                state[r] = x_c
                            else:
                                state[r] = self._rest(pcv, row)
                        r += 1
        return P, seg_t, seg_v, nseg, state

    def _fault(self, j: int, kind: str, mag: float, start: float) -> tuple[Fault, ...]:
        """``(make_fault(kind, mag, start),)``, cached (the copies before a detection repeat)."""
        key = (j, mag, start)
        fl = self._fault_cache.get(key)
        if fl is None:
            fl = (make_fault(kind, mag, start),)
            if len(self._fault_cache) > 4096:
                self._fault_cache.clear()
            self._fault_cache[key] = fl
        return fl

    def _check(
        self, j: int, mag: float, row: np.ndarray, centre: np.ndarray, pv: np.ndarray, t1: float
    ) -> None:
        """The schedule's validation of a template row (``check_row``) against the parameters
        at ``centre`` (values ``pv``), once per magnitude and values of the parameters the
        kind touches (all that the check reads)."""
        key = (j, mag, pv[self._touched[j]].tobytes())
        if key in self._checked:
            return
        check_row(row, self._params_at(centre), t1, HORIZON)
        if len(self._checked) > 4096:
            self._checked.clear()
        self._checked.add(key)

    def _rest(self, pv: np.ndarray, row0: np.ndarray) -> np.ndarray:
        """``rest_state`` at the operating point of the parameter values ``pv`` under first
        segment ``row0`` (its formula on the values, without the parameter object), cached by
        (parameter values, first segment)."""
        key = (pv.tobytes(), row0.tobytes())
        x = self._rest_cache.get(key)
        if x is None:
            Pe = np.empty(pv.size)
            effective_params(pv, row0, 0.0, Pe)
            xv, p = effective_inputs(float(self.valve), float(self.supply), row0, 0.0)
            pL = steady_pressure(xv, p, Pe[I_CL], flow_gain(Pe))
            y = Pe[I_A] * pL / (10.0 * Pe[I_K]) if Pe[I_K] > 0 else 0.0
            x = np.array([y, 0.0, pL, 0.0])
            if len(self._rest_cache) > 4096:
                self._rest_cache.clear()
            self._rest_cache[key] = x
        return x

    def step(self, valve: np.ndarray, supply: np.ndarray, *, check: bool = True) -> None:
        """Advance every copy by one sample; ``valve``, ``supply`` (n,) per episode
        (``check=False``: float64 commands the caller validated, see ``NHMSStepper.step``)."""
        self.stepper.step(np.repeat(valve, self.R), np.repeat(supply, self.R), check=check)

    def step_rows(self, u1: np.ndarray, u2: np.ndarray, *, check: bool = True) -> None:
        """:meth:`step` with the commands already repeated per row, ``u1``, ``u2`` (n R,)."""
        self.stepper.step(u1, u2, check=check)

    # ------------------------------------------------------------ signatures
    def signatures(
        self, Y: np.ndarray, k: np.ndarray, onset: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Centre outputs, nuisance sensitivities and fault signatures from copy outputs.

        ``Y`` (..., R, 2) copy outputs at samples ``k`` (broadcast against ``...``) with the
        onset models ``onset`` (sample index, -1 none) and copy parameters ``theta``
        (..., 2, K, 2). Returns ``c`` (..., 2), ``N``
        (..., D, 2), ``S1`` and ``S2`` (..., V, 2) with V = 2 len(FAULT_KINDS): the kinds of
        :data:`FAULT_KINDS` present from the start, then with the estimated onset.
        """
        c = Y[..., 0, :]
        N = (Y[..., 1 : 1 + self.D, :] - c[..., None, :]) / self.steps[:, None]
        lead = Y.shape[:-2]
        nk = len(FAULT_KINDS)
        S1 = np.zeros((*lead, 2 * nk, 2))
        S2 = np.zeros((*lead, 2 * nk, 2))
        active = np.asarray(k >= onset) & np.asarray(onset >= 0)
        for model in (0, 1):
            base = 1 + self.D + model * 2 * self.K
            d = Y[..., base : base + 2 * self.K, :] - c[..., None, :]
            d1, d2 = d[..., 0::2, :], d[..., 1::2, :]
            t1 = theta[..., model, :, 0:1]
            t2 = theta[..., model, :, 1:2]
            den = t1 * t2 * (t2 - t1)
            s1 = (d1 * t2 * t2 - d2 * t1 * t1) / den
            s2 = (d2 * t1 - d1 * t2) / den
            for v, kind in enumerate(FAULT_KINDS):
                j = _SIM_INDEX[v]
                col = model * nk + v
                if j >= 0:
                    S1[..., col, :] = s1[..., j, :]
                    S2[..., col, :] = s2[..., j, :]
                else:
                    ch = _SENSOR_CHANNEL[kind]
                    S1[..., col, ch] = 1.0 if model == 0 else active
        return c, N, S1, S2

    # ---------------------------------------------------------------- replay
    def replay(
        self,
        episodes: Sequence[int] | np.ndarray,
        centres: np.ndarray,
        onsets: np.ndarray,
        thetas: np.ndarray,
        commands: np.ndarray,
        n_samples: int,
    ) -> np.ndarray:
        """Restart ``episodes`` with new centres, onsets and copy parameters (len, 2, K, 2) and
        re-run their commands.

        ``commands`` (len(episodes), >= n_samples - 1, 2) are the applied (valve, supply) of
        each step. Returns the copies' outputs at samples 0..n_samples-1, shape
        (n_samples, len(episodes), R, 2); the episodes' rows are left at sample
        ``n_samples - 1``, as if they had been stepped all along.
        """
        m = len(episodes)
        R = self.R
        for i, b in enumerate(episodes):
            self.centre[b] = centres[i]
            self.onset[b] = onsets[i]
            self.theta[b] = thetas[i]
        P, seg_t, seg_v, nseg, x = self.arrays(centres, onsets, thetas)
        k = np.zeros(m * R, dtype=np.int64)
        jseg = np.zeros(m * R, dtype=np.int64)
        h = np.full(m * R, self.dt)
        status = np.zeros(m * R, dtype=np.int64)
        fail_t = np.zeros(m * R)
        out = np.empty((n_samples, m, R, 2))
        # one compiled loop over the samples (the stepper's kernel; _replay_kernels)
        bad = launch(
            _replay_parallel, _replay, m * R,
            x, k, np.ascontiguousarray(commands, dtype=np.float64), R, P, seg_t, seg_v, nseg,
            jseg, h, self.dt, RTOL, ATOL, status, fail_t, out,
        )  # fmt: skip
        if bad >= 0:
            raise_failure(int(status[bad]), float(fail_t[bad]), x[bad], bad)
        rows = (np.asarray(episodes)[:, None] * R + np.arange(R)).ravel()
        refs = self._references(rows.size)
        self.stepper.load(rows, P, seg_t, seg_v, nseg, x, *refs, k=k, h=h, jseg=jseg)
        return out
