"""The built-in fault kinds simulate bit for bit as before faults became declarations.

``tests/nhms_env/data/builtin_faults.npz`` holds these arrays as computed by main's code before
faults became declarations (``python tests/nhms_env/test_fault_regression.py`` wrote it); the
regression test recomputes them and requires them bit for bit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

_EFFECTIVE = ("cL", "Fc", "Fs", "sigma2", "valve_gain", "valve_bias", "supply_gain", "supply_bias")
FIXTURE = Path(__file__).parent / "data" / "builtin_faults.npz"


def _cases() -> dict[str, list]:
    from nhms_env import ActuatorFault, FrictionFault, LeakageFault, SensorFault

    return {
        "leak": [
            LeakageFault(0.1, 0.05, end=0.5),
            LeakageFault(0.2, 0.04, end=0.9, ramp=0.3),
            LeakageFault(0.35, 0.03, ramp=0.2),
        ],
        "friction": [
            FrictionFault(0.1, end=0.6, coulomb=2.0, stiction=1.5, viscous=3.0),
            FrictionFault(0.4, coulomb=0.7, stiction=1.2, viscous=0.0),
        ],
        "actuator": [
            ActuatorFault("valve", 0.1, end=0.7, bias=2e-5, gain=0.8),
            ActuatorFault("supply", 0.2, bias=-5.0, gain=0.9),
            ActuatorFault("valve", 0.5, gain=1.1),
        ],
        "sensor": [
            SensorFault("position", 0.1, end=0.6, bias=1e-3, drift=2e-3, noise_scale=2.0),
            SensorFault("pressure", 0.3, bias=-0.7, drift=0.5, noise_scale=0.5),
            SensorFault("pressure", 0.5, end=0.8, bias=0.2),
        ],
        "all": [
            LeakageFault(0.15, 0.05, ramp=0.25),
            FrictionFault(0.3, coulomb=2.0, stiction=2.0, viscous=2.0),
            ActuatorFault("valve", 0.45, gain=0.8),
            SensorFault("pressure", 0.6, bias=0.5),
        ],
    }


def compute() -> dict[str, np.ndarray]:
    """Every array of the fixture, by name."""
    from nhms_env import NHMSParameters, NHMSStepper, SensorNoise, simulate, simulate_batch

    out: dict[str, np.ndarray] = {}
    prm = NHMSParameters(cL=0.05)
    valve = lambda t: 2e-4 + 1e-4 * np.sin(2 * np.pi * 3 * t)  # noqa: E731
    signals = ("y", "v", "pL", "z", "y1", "y2", "x_v", "p", "cL", "Fc", "Fs", "sigma2")
    cases = _cases()
    for name, faults in cases.items():
        tr = simulate(1.0, valve=valve, faults=faults, params=prm, seed=7)
        for s in signals:
            out[f"simulate/{name}/{s}"] = np.asarray(getattr(tr, s))
    bt = simulate_batch(
        0.5, valve=2e-4, faults=[cases["leak"], cases["actuator"], cases["all"]], seeds=[3, 4, 5]
    )
    for s in ("y", "pL", "y1", "y2", "cL", "x_v"):
        out[f"batch/{s}"] = np.asarray(getattr(bt, s))
    st = NHMSStepper(3)
    for i, name in enumerate(("leak", "friction", "all")):
        st.configure(i, params=prm, faults=cases[name], valve=2e-4)
    rows, eff = [], []
    for k in range(800):
        rows.append(st.step(np.full(3, 2e-4 + 1e-4 * np.sin(0.01 * k)), np.full(3, 80.0)).copy())
        if k % 50 == 0:
            e = st.effective()
            eff.append(np.stack([e[key] for key in _EFFECTIVE]))
    out["stepper/state"] = np.stack(rows)
    out["stepper/effective"] = np.stack(eff)
    from nhms_env.envs import NHMSEnv

    for name in ("leak", "sensor", "all"):
        env = NHMSEnv(faults=cases[name], noise=SensorNoise(), horizon=None)
        obs, info = env.reset(seed=11)
        seq, truth = [obs], []
        for k in range(700):
            obs, *_, info = env.step(np.array([np.sin(0.02 * k), np.cos(0.013 * k)]))
            seq.append(obs)
            truth.append([info[key] for key in ("cL", "Fc", "Fs", "sigma2", "valve_gain")])
        out[f"env/{name}/obs"] = np.stack(seq)
        out[f"env/{name}/truth"] = np.array(truth)
    return out


@pytest.fixture(scope="module")
def now() -> dict[str, np.ndarray]:
    return compute()


def test_fixture_covers_every_loop(now: dict[str, np.ndarray]) -> None:
    with np.load(FIXTURE) as saved:
        assert sorted(saved.files) == sorted(now)
        prefixes = {k.split("/")[0] for k in saved.files}
    assert prefixes == {"simulate", "batch", "stepper", "env"}


# The reported c_L during a leakage ramp was ``cL + (A0 + A1 tau)`` while the integrator used
# ``(cL + A0) + A1 tau``; both now come from the one effective-value function, so the report is
# what the integrator used, within 1 ulp of the old report. Everything else is bit for bit.
_REPORTED_CL = ("simulate/leak/cL", "simulate/all/cL", "stepper/effective")


def test_builtin_trajectories_unchanged(now: dict[str, np.ndarray]) -> None:
    with np.load(FIXTURE) as saved:
        for key in saved.files:
            if key in _REPORTED_CL:
                np.testing.assert_array_max_ulp(now[key], saved[key], maxulp=1)
            else:
                np.testing.assert_array_equal(now[key], saved[key], err_msg=key, strict=True)


if __name__ == "__main__":
    FIXTURE.parent.mkdir(exist_ok=True)
    arrays: dict[str, Any] = compute()
    np.savez_compressed(FIXTURE, **arrays)
    print(f"wrote {FIXTURE}")
