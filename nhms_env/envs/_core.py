"""The batched engine shared by the single env and the native vector env.

One :class:`nhms_env.NHMSStepper` holds all plants; a step is one compiled call
(:mod:`nhms_env.envs._kernels`: commands, PID, integration, measurement, reward). Measurement
noise comes from one Generator per plant, drawn in blocks. A plant's trajectory therefore
depends only on its own Generator and actions: plant i of a batch is bit for bit a batch of
one (the vector-vs-single contract).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._schedule import I_SUPPLY, I_VALVE, SEG_GENERAL, effective_value, gain_and_bias, identity_row
from .._threads import NumbaThreads, launch
from ..faults import MEASUREMENTS, Fault
from ..params import PARAMETER_NAMES, NHMSParameters
from ..simulator import ATOL, RTOL, _raise_failure
from ..stepper import NHMSStepper
from ..uncertainty import PlantDraw
from . import _kernels as _k
from ._config import EnvConfig
from .fault_sampler import FAULT_KINDS

__all__ = ["EnvConfig", "PlantBatch"]

#: Noise samples drawn per Generator call (per plant); amortises the Python call.
NOISE_BLOCK = 1024
_KIND_INDEX = {k: i for i, k in enumerate(FAULT_KINDS)}
# The parameters the infos report, as indices into the parameter vector.
_EFF_PARAMS = tuple(PARAMETER_NAMES.index(n) for n in ("cL", "Fc", "Fs", "sigma2"))


# one save/restore of numba's thread count for the envs and the isolator
_Threads = NumbaThreads


class PlantBatch:
    """n plants of one configuration: reset, act, measure, ground truth."""

    def __init__(self, n: int, cfg: EnvConfig) -> None:
        self.n = n
        self.cfg = cfg
        self.stepper = NHMSStepper(n, cfg.dt)
        self._threads = _Threads(cfg.num_threads)
        self.rngs: list[np.random.Generator | None] = [None] * n
        self._noise = np.zeros((n, NOISE_BLOCK, 2))
        self._npos = np.zeros(n, dtype=np.int64)
        self._left = NOISE_BLOCK  # steps until some plant's noise block runs out
        self._rows = np.arange(n)
        nz = cfg.noise
        self._std = np.array([nz.position_std, nz.pressure_std])
        pc = cfg.pid
        self._cfg = np.zeros(_k.N_CFG)
        self._cfg[[_k.C_VALVE, _k.C_VALVE_RANGE, _k.C_SUPPLY, _k.C_SUPPLY_RANGE]] = (
            cfg.valve,
            cfg.valve_range,
            cfg.supply,
            cfg.supply_range,
        )
        self._cfg[_k.C_ENERGY] = cfg.energy_weight
        self._cfg[_k.C_DT] = cfg.dt
        self._cfg[_k.C_SETPOINT] = cfg.setpoint
        if pc is not None:
            self._cfg[_k.C_HAS_PID] = 1.0
            self._cfg[[_k.C_KP, _k.C_KI, _k.C_KD, _k.C_LIMIT]] = (pc.kp, pc.ki, pc.kd, pc.limit)
            self._cfg[_k.C_ALPHA] = pc.tau_d / (pc.tau_d + cfg.dt)
        # PID rows: integral, filtered derivative, previous measured position, correction
        self.pid = np.zeros((n, 4))
        self.pid[:, 2] = cfg.setpoint
        self._new = np.zeros((n, _k._NS))
        self._a = np.zeros((n, 2))
        self.rewards = np.zeros(n)
        self._status = np.zeros(n, dtype=np.int64)
        self._fail_t = np.zeros(n)
        self.u = np.zeros((n, 2))
        self.u[:, 0] = cfg.valve
        self.u[:, 1] = cfg.supply
        self.obs = np.zeros((n, 4))
        # Measurement effects, padded to the widest plant: sample indices [k0, k1),
        # magnitude, rate, ramp [s], sensor (0 position, 1 pressure), mode (_k.SF_ADD...).
        self._sf = np.zeros((n, 0, _k.N_SF))
        self._any_sensor = False
        # Per plant: fault schedule, events (sample indices), ground truth caches.
        self.kind: list[str] = ["no_fault"] * n
        self.scenarios = np.array(self.kind, dtype=object)  # kind as an array, for infos
        self.faults: list[tuple[Fault, ...]] = [()] * n
        self._seg: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros(1), identity_row()[None])] * n
        self._events: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * n
        self._next_event = np.full(n, np.iinfo(np.int64).max)
        self._ramp = np.zeros(n, dtype=bool)
        self._any_ramp = False
        self.eff = np.zeros((n, 8))  # cL, Fc, Fs, sigma2, gv, bv, gs, bs
        self.active_kinds = np.zeros((n, len(FAULT_KINDS)), dtype=bool)
        self.active_faults: list[tuple[Fault, ...]] = [()] * n
        self.labels = np.empty(n, dtype=object)
        self.labels[:] = [()] * n
        # True plant of each episode (plant_uncertainty) and its noise scale per sensor.
        self.plants: list[PlantDraw | None] = [None] * n
        self._plant_infos = np.empty(n, dtype=object)
        self._plant_infos[:] = [{} for _ in range(n)]
        self._nscale = np.ones((n, 2))

    # ------------------------------------------------------------------ reset
    def reset_plant(self, i: int, rng: np.random.Generator) -> None:
        """Restart plant i at sample 0, drawing its faults (sampler) then its first noise block."""
        cfg = self.cfg
        self.rngs[i] = rng
        if cfg.fault_sampler is not None:
            kind, fl = cfg.fault_sampler.sample(rng, cfg.dt)
        else:
            fl = cfg.faults
            kind = "+".join(sorted({f.label for f in fl})) or "no_fault"
        self.kind[i] = kind
        self.scenarios[i] = kind
        self.faults[i] = fl
        prm = self._draw_plant(i, rng)
        self.stepper.configure(i, params=prm, faults=fl, valve=cfg.valve, supply=cfg.supply)
        self._seg[i] = self.stepper.schedule(i)  # compiled once, by configure
        ev = set()
        for f in fl:
            for te in f.event_times():
                ev.add(max(0, math.ceil(te / cfg.dt - 1e-9)))
        self._events[i] = np.array(sorted(ev), dtype=np.int64)
        self._set_sensor_faults(i, fl)
        self._noise[i] = rng.standard_normal((NOISE_BLOCK, 2)) * self._nscale[i]
        self._npos[i] = 0
        self.u[i, 0] = cfg.valve
        self.u[i, 1] = cfg.supply
        self._refresh(np.array([i]))
        st = self.stepper
        _k.observe_plant(
            i, self._cfg, self.obs, cfg.obs_low, cfg.obs_high, self._noise, self._npos,
            self._std, self._sf, st.state, st.k, self.u,
        )  # fmt: skip
        self.pid[i] = (0.0, 0.0, self.obs[i, 0], 0.0)
        self._left = NOISE_BLOCK - int(self._npos.max())

    def _draw_plant(self, i: int, rng: np.random.Generator) -> NHMSParameters:
        """Plant i's true parameters: the nominal ones, or a draw of ``plant_uncertainty``
        from a child of ``rng`` (spawned, so the fault and noise draws are the same with and
        without plant uncertainty: paired comparisons across mismatch settings)."""
        cfg = self.cfg
        pu = cfg.plant_uncertainty
        if pu is None:
            self.plants[i] = None
            self._plant_infos[i] = {}
            self._nscale[i] = 1.0
            return cfg.params
        child = rng.spawn(1)[0]
        nz = cfg.noise
        draw = pu.draw(child, cfg.params, nz.pressure_std, nz.position_std)
        self.plants[i] = draw
        self._plant_infos[i] = draw.as_dict()
        self._nscale[i] = (
            draw.position_std / nz.position_std if nz.position_std > 0 else 1.0,
            draw.pressure_std / nz.pressure_std if nz.pressure_std > 0 else 1.0,
        )
        return draw.params

    def plant_info(self, i: int) -> dict[str, float]:
        """The drawn values of plant i's uncertain quantities (empty without uncertainty)."""
        return dict(self._plant_infos[i])

    def _set_sensor_faults(self, i: int, fl: tuple[Fault, ...]) -> None:
        dt = self.cfg.dt
        rows = []
        for f in fl:
            k0 = math.ceil(f.start / dt - 1e-9)
            k1 = np.inf if f.end is None else math.ceil(f.end / dt - 1e-9)
            for e in f.effects():
                if e.target in MEASUREMENTS:
                    sensor = 0.0 if e.target == "y1" else 1.0
                    mode = _k.SF_MODES.index(e.mode)
                    rows.append((k0, k1, e.magnitude, e.rate, e.ramp, sensor, mode))
        if len(rows) > self._sf.shape[1]:
            self._sf = np.pad(self._sf, ((0, 0), (0, len(rows) - self._sf.shape[1]), (0, 0)))
        self._sf[i] = 0.0
        self._sf[i, :, 0] = np.inf  # inactive padding
        for j, r in enumerate(rows):
            self._sf[i, j] = r
        self._any_sensor = bool(np.isfinite(self._sf[:, :, 0]).any())

    # --------------------------------------------------------------- per step
    def _refresh(self, idx: np.ndarray) -> None:
        """Recompute ground truth (effective parameters, active faults) of plants ``idx``."""
        st = self.stepper
        P = st.P
        for i in idx:
            i = int(i)
            k = int(st.k[i])
            t = k * self.cfg.dt
            seg_t, seg_v = self._seg[i]
            j = int(np.searchsorted(seg_t, t, side="right") - 1)
            row = seg_v[j]
            tau = t - seg_t[j]
            gv, bv = gain_and_bias(row, I_VALVE, tau)
            gs, bs = gain_and_bias(row, I_SUPPLY, tau)
            self.eff[i] = (
                *(effective_value(P[i, c], row, c, tau) for c in _EFF_PARAMS),
                gv,
                bv,
                gs,
                bs,
            )
            self._ramp[i] = bool((row[1:SEG_GENERAL:2] != 0.0).any())
            self._any_ramp = bool(self._ramp.any())
            dt = self.cfg.dt
            act = tuple(
                f
                for f in self.faults[i]
                if math.ceil(f.start / dt - 1e-9) <= k
                and (f.end is None or k < math.ceil(f.end / dt - 1e-9))
            )
            self.active_faults[i] = act
            self.active_kinds[i] = False
            for f in act:
                if f.label in _KIND_INDEX:  # a kind of the user's has no column
                    self.active_kinds[i, _KIND_INDEX[f.label]] = True
            self.labels[i] = tuple(f.label for f in act)
            ev = self._events[i]
            later = ev[ev > k]
            self._next_event[i] = later[0] if later.size else np.iinfo(np.int64).max

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply actions (n, 2) for one sample; returns the clipped actions.

        Commands, PID, integration, measurement and the rewards (:attr:`rewards`,
        ``-energy_weight * mean(a^2)`` per plant) in one compiled call.
        """
        cfg = self.cfg
        st = self.stepper
        with self._threads:
            r = launch(
                _k.env_step,
                _k.env_step_serial,
                self.n,
                action, self._cfg, self.pid, self.obs, cfg.obs_low, cfg.obs_high, self._noise,
                self._npos, self._std, self._sf, st.state, st.k, st.P, st._seg_t, st._seg_v,
                st._nseg, st._jseg, st._h, RTOL, ATOL, self.u, self._a, self.rewards,
                self._status, self._fail_t, self._new,
            )  # fmt: skip
        if r >= 0:
            _raise_failure(
                int(self._status[r]), float(self._fail_t[r]), self._new[r, _k._X : _k._X + 4], r
            )
        k = st.k
        if self._any_ramp or (k >= self._next_event).any():
            self._refresh(np.flatnonzero((k >= self._next_event) | self._ramp))
        self._left -= 1
        if self._left <= 0:
            self._refill()
        return self._a

    def after_step(self) -> None:
        """The Python part of :meth:`step` after its compiled call, for a caller that made
        that call itself (the active env's one-call step): the ground truth at fault events
        (and during ramps), and the next noise blocks of the plants that used theirs up."""
        k = self.stepper.k
        due = int(k[0]) >= self._next_event[0] if self.n == 1 else (k >= self._next_event).any()
        if self._any_ramp or due:
            self._refresh(np.flatnonzero((k >= self._next_event) | self._ramp))
        self._left -= 1
        if self._left <= 0:
            self._refill()

    def _refill(self) -> None:
        """New noise blocks for the plants whose block is used up."""
        for i in np.flatnonzero(self._npos >= NOISE_BLOCK):
            rng = self.rngs[int(i)]
            assert rng is not None
            self._noise[i] = rng.standard_normal((NOISE_BLOCK, 2)) * self._nscale[i]
            self._npos[i] = 0
        self._left = NOISE_BLOCK - int(self._npos.max())

    def info_arrays(self) -> dict[str, Any]:
        """Ground truth of all plants as fresh arrays (one row per plant)."""
        st = self.stepper
        e = self.eff.copy()  # one copy; the columns below are views of it
        return {
            "t": st.k * self.cfg.dt,
            "state": st.state.copy(),
            "cL": e[:, 0],
            "Fc": e[:, 1],
            "Fs": e[:, 2],
            "sigma2": e[:, 3],
            "valve_gain": e[:, 4],
            "valve_bias": e[:, 5],
            "supply_gain": e[:, 6],
            "supply_bias": e[:, 7],
            "fault_active": self.active_kinds.copy(),
            "labels": self.labels.copy(),
            "scenario": self.scenarios.copy(),
            "plant": self._plant_infos.copy(),
        }

    def info_one(self, i: int) -> dict[str, Any]:
        """Ground truth of plant i as Python scalars / small arrays."""
        st = self.stepper
        e = self.eff[i]
        return {
            "t": float(st.k[i] * self.cfg.dt),
            "state": st.state[i].copy(),
            "cL": float(e[0]),
            "Fc": float(e[1]),
            "Fs": float(e[2]),
            "sigma2": float(e[3]),
            "valve_gain": float(e[4]),
            "valve_bias": float(e[5]),
            "supply_gain": float(e[6]),
            "supply_bias": float(e[7]),
            "fault_active": self.active_kinds[i].copy(),
            "labels": self.labels[i],
            "faults": self.active_faults[i],
            "scenario": self.kind[i],
            "plant": self.plant_info(i),
        }
