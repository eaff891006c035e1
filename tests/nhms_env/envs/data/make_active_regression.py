"""Record the active env's beliefs and decisions on fixed seeded episodes (regression fixture).

Run from the repository root with main's code (before the isolator was compiled, issue 18):

    python tests/nhms_env/envs/data/make_active_regression.py

It writes ``active_regression.npz`` next to this file: per case (single env / vector env,
with and without plant uncertainty) every step's belief, decision and reward
and the final detection, onset and isolation. ``test_active_regression.py`` replays the
same episodes with the current code and requires the same numbers to 1e-9.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from nhms_env import FaultSampler
from nhms_env.envs import NHMSActiveDiagnosisEnv, NHMSActiveDiagnosisVectorEnv

OUT = Path(__file__).with_name("active_regression.npz")
FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
SEEDS = (0, 1, 2, 3, 5, 8)
VEC_SEED = 20  # sub-env i of the vector case is a single env reset with VEC_SEED + i


def case_kwargs(name: str) -> dict[str, Any]:
    """Env arguments of a case: ``nominal`` (faults predate the episode, exact model) or
    ``mismatch`` (full plant uncertainty, onset uniform on [0, 0.4] s)."""
    if name == "nominal":
        return {"horizon": 300}
    return {
        "horizon": 500,
        "plant_uncertainty": FULL,
        "fault_sampler": FaultSampler(onset=(0.0, 0.4)),
    }


def actions(seed: int, horizon: int) -> np.ndarray:
    """A seeded perturbation: small white noise with two strong pulses (float64, (T, 2))."""
    rng = np.random.default_rng(1000 + seed)
    a = 0.15 * rng.standard_normal((horizon, 2))
    a[120:126] = (0.9, -0.6)
    a[260:264] = (-0.8, 0.9)
    return np.clip(a, -1.0, 1.0)


def run_single(name: str, seed: int) -> dict[str, np.ndarray]:
    kw = case_kwargs(name)
    env = NHMSActiveDiagnosisEnv(**kw)
    _, info = env.reset(seed=seed)
    rec: dict[str, list[Any]] = {"belief": [info["belief"]], "reward": []}
    for a in actions(seed, kw["horizon"]):
        _, r, _, _, info = env.step(a)
        rec["belief"].append(info["belief"])
        rec["reward"].append(r)
    h = env.isolator.hypotheses
    out = {k: np.asarray(v, dtype=np.float64) for k, v in rec.items()}
    out["decision"] = np.array([list(h).index(d) for d in _decisions(out["belief"])])
    out["final"] = np.array(
        [
            -1 if info["detection_step"] is None else info["detection_step"],
            -1 if info["onset_estimate"] is None else round(info["onset_estimate"] / 1e-3),
            -1 if info["isolation_step"] is None else info["isolation_step"],
            -1 if info["isolated"] is None else list(h).index(info["isolated"]),
            list(h).index(info["decision"]),
        ]
    )
    return out


def _decisions(belief: np.ndarray) -> list[str]:
    from nhms_env.envs.fault_sampler import HYPOTHESES

    return [HYPOTHESES[int(np.flatnonzero(b >= b.max() * (1 - 1e-6))[0])] for b in belief]


def run_vector(name: str, n: int = 3) -> dict[str, np.ndarray]:
    kw = case_kwargs(name)
    env = NHMSActiveDiagnosisVectorEnv(num_envs=n, **kw)
    _, info = env.reset(seed=VEC_SEED)
    acts = np.stack([actions(VEC_SEED + i, kw["horizon"]) for i in range(n)], axis=1)
    rec: dict[str, list[Any]] = {"belief": [info["belief"]], "reward": []}
    dec = [info["decision"]]
    for a in acts:
        _, r, _, _, info = env.step(a)
        rec["belief"].append(info["belief"])
        rec["reward"].append(r)
        dec.append(info["decision"])
    out = {k: np.asarray(v, dtype=np.float64) for k, v in rec.items()}
    out["decision"] = np.asarray(dec)
    out["final"] = np.stack(
        [
            info["detection_step"],
            np.where(np.isnan(info["onset_estimate"]), -1, np.round(info["onset_estimate"] / 1e-3)),
            info["isolation_step"],
            info["isolated"],
            info["decision"],
        ]
    ).astype(np.int64)
    return out


def record() -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for name in ("nominal", "mismatch"):
        for seed in SEEDS:
            for key, v in run_single(name, seed).items():
                arrays[f"single/{name}/{seed}/{key}"] = v
        for key, v in run_vector(name).items():
            arrays[f"vector/{name}/{key}"] = v
    return arrays


if __name__ == "__main__":
    data: dict[str, Any] = record()
    np.savez_compressed(OUT, **data)
    for k in sorted(data):
        if k.endswith("/final"):
            print(k, data[k].tolist())
