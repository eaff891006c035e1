"""Record the digests of test_fused_step.py: run with the code to hold the env to.

    PYTHONPATH=<checkout> python tests/nhms_env/envs/data/make_fused_step_digests.py

Recorded with the code before the one-call step (a088b91, the step-by-step path and the
posterior before its grid sum skipped exact zeros), on the machine of the recording; written
to fused_step_digests.json next to this script.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from nhms_env import FaultSampler

MISMATCH = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
#: (name, env kwargs, seed, steps, action scale)
CASES: list[tuple[str, dict[str, Any], int, int, float]] = [
    ("mismatch", {"plant_uncertainty": MISMATCH}, 0, 600, 0.3),
    ("mismatch", {"plant_uncertainty": MISMATCH}, 3, 600, 0.3),
    ("mismatch", {"plant_uncertainty": MISMATCH}, 6, 600, 0.3),
    (
        "budget",
        {
            "plant_uncertainty": MISMATCH,
            "energy_budget": 0.006,
            "shaping_gamma": 0.99,
            "normalize_obs": True,
        },
        1,
        600,
        0.5,
    ),
    ("nominal", {}, 2, 600, 0.3),
]
INFO_INTS = ("detection_step", "isolation_step")


def run(kw: dict[str, Any], seed: int, steps: int, scale: float) -> dict[str, np.ndarray]:
    env = gym.make(
        "nhms_env/NHMSActiveDiagnosis-v0", horizon=steps,
        fault_sampler=FaultSampler(onset=(0.0, 0.5)), **kw,
    )  # fmt: skip
    acts = scale * np.random.default_rng(100 + seed).standard_normal((steps, 2))
    o, info = env.reset(seed=seed)
    obs, rew, ints, energy = [o], [], [], []
    for a in acts:
        o, r, _, _, info = env.step(a)
        obs.append(o)
        rew.append(r)
        ints.append([-1 if info[k] is None else info[k] for k in INFO_INTS])
        energy.append(info["energy"])
    return {
        "obs": np.array(obs),
        "reward": np.array(rew),
        "ints": np.array(ints, dtype=np.int64),
        "energy": np.array(energy),
        "belief": np.array(info["belief"]),
    }


def digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def main() -> None:
    out = []
    for name, kw, seed, steps, scale in CASES:
        got = run(kw, seed, steps, scale)
        out.append(
            {
                "case": name,
                "seed": seed,
                "digests": {k: digest(v) for k, v in got.items()},
                "final_belief": got["belief"].tolist(),
            }
        )
    Path(__file__).with_name("fused_step_digests.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
