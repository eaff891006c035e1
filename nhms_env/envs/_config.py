"""Validated configuration of the NHMS envs (shared by the single, vector and active envs)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from .._schedule import check_faults, compile_schedule
from .._validate import positive_integer, positive_number, real_number
from ..faults import Fault
from ..model import steady_pressure
from ..params import NHMSParameters
from ..simulator import SUPPLY_LIMIT, VALVE_LIMIT, SensorNoise
from ..stepper import HORIZON
from ..uncertainty import PlantUncertainty
from ._pid import PIDConfig
from .fault_sampler import FaultSampler

__all__ = ["EnvConfig"]

_MAX_THREADS: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]


@dataclass(frozen=True)
class EnvConfig:
    """Validated configuration of an NHMS env (see :class:`nhms_env.envs.NHMSEnv`)."""

    params: NHMSParameters
    dt: float
    valve: float
    supply: float
    valve_range: float
    supply_range: float
    faults: tuple[Fault, ...]
    fault_sampler: FaultSampler | None
    noise: SensorNoise
    pid: PIDConfig | None
    energy_weight: float
    num_threads: int | None
    obs_low: np.ndarray
    obs_high: np.ndarray
    setpoint: float
    plant_uncertainty: PlantUncertainty | None = None

    @classmethod
    def build(
        cls,
        *,
        params: NHMSParameters | None,
        dt: float,
        valve: float,
        supply: float,
        valve_range: float,
        supply_range: float,
        faults: Sequence[Fault] | None,
        fault_sampler: FaultSampler | None,
        noise: SensorNoise | None,
        pid: PIDConfig | bool | None,
        energy_weight: float,
        num_threads: int | None,
        plant_uncertainty: Any = None,
    ) -> EnvConfig:
        prm = NHMSParameters.with_base_leakage() if params is None else params
        if not isinstance(prm, NHMSParameters):
            raise ValueError(f"params must be an NHMSParameters instance or None, got {params!r}")
        if prm.k <= 0:
            raise ValueError(
                f"params.k must be > 0 N/m: the env needs a spring to have a rest position, "
                f"got {prm.k}"
            )
        h = positive_number("dt", dt, "s")
        if h > 0.1:
            raise ValueError(f"dt must be at most 0.1 s (one step is one sensor sample), got {h}")
        x0 = real_number("valve", valve, "m")
        dx = positive_number("valve_range", valve_range, "m", zero=True)
        p0 = positive_number("supply", supply, "bar")
        dp = positive_number("supply_range", supply_range, "bar", zero=True)
        if pid is True:
            pid = PIDConfig()
        elif pid is False:
            pid = None
        if pid is not None and not isinstance(pid, PIDConfig):
            raise ValueError(f"pid must be a PIDConfig, True, False or None, got {pid!r}")
        lim = 0.0 if pid is None else pid.limit
        if not (math.isfinite(x0) and abs(x0) + dx + lim <= VALVE_LIMIT):
            raise ValueError(
                f"valve ({x0} m) +- valve_range ({dx} m) +- the PID limit ({lim} m) must stay in "
                f"[-{VALVE_LIMIT}, {VALVE_LIMIT}] m (x_v is in metres, not millimetres)"
            )
        if x0 - dx - lim <= 0.0 < x0 or x0 < 0.0 <= x0 + dx + lim:
            raise ValueError(
                f"valve ({x0} m) +- valve_range ({dx} m) +- PID limit ({lim} m) must not cross "
                "0: the residuals and the operating point need one flow direction"
            )
        if not (p0 - dp > 0.0 and p0 + dp <= SUPPLY_LIMIT):
            raise ValueError(
                f"supply ({p0} bar) +- supply_range ({dp} bar) must stay in (0, {SUPPLY_LIMIT}] bar"
            )
        if faults is not None and fault_sampler is not None:
            raise ValueError("give either faults (a fixed schedule) or fault_sampler, not both")
        fl = check_faults(() if faults is None else faults)
        compile_schedule(fl, h, HORIZON, prm.cL)  # raises ValueError on e.g. negative c_L
        if fault_sampler is not None and not isinstance(fault_sampler, FaultSampler):
            raise ValueError(f"fault_sampler must be a FaultSampler or None, got {fault_sampler!r}")
        nz = SensorNoise() if noise is None else noise
        if not isinstance(nz, SensorNoise):
            raise ValueError(f"noise must be a SensorNoise or None, got {noise!r}")
        ew = positive_number("energy_weight", energy_weight, "per unit action^2", zero=True)
        if num_threads is not None:
            allowed = f"None or an int in [1, {_MAX_THREADS}]"
            num_threads = positive_integer("num_threads", num_threads, allowed)
            if num_threads > _MAX_THREADS:
                raise ValueError(f"num_threads must be {allowed}, got {num_threads!r}")
        pu = None if plant_uncertainty is None else PlantUncertainty.parse(plant_uncertainty)
        pL0 = steady_pressure(x0, p0, prm.cL, prm.flow_gain)
        y_rest = prm.A * pL0 / (10.0 * prm.k)
        setpoint = y_rest if pid is None or pid.setpoint is None else pid.setpoint
        pmax = p0 + dp
        ybound = 2.0 * prm.A * pmax / (10.0 * prm.k) + 1.0
        pbound = 2.0 * pmax + 10.0
        low = np.array([-ybound, -pbound, x0 - dx - lim, p0 - dp])
        high = np.array([ybound, pbound, x0 + dx + lim, p0 + dp])
        return cls(
            params=prm,
            dt=h,
            valve=x0,
            supply=p0,
            valve_range=dx,
            supply_range=dp,
            faults=fl,
            fault_sampler=fault_sampler,
            noise=nz,
            pid=pid,
            energy_weight=ew,
            num_threads=num_threads,
            obs_low=low,
            obs_high=high,
            setpoint=float(setpoint),
            plant_uncertainty=pu,
        )
