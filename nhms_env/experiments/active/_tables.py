"""The tables of a policy comparison: episodes, policies, McNemar pairs, confusion, reliability."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from detectors import clopper_pearson

from ._config import ActiveConfig

__all__ = [
    "POLICY_COLUMNS",
    "confusion_frame",
    "episodes_frame",
    "mcnemar_frame",
    "policies_frame",
    "reliability_frame",
]

#: Columns of ``policies.csv``, in order.
POLICY_COLUMNS = (
    "policy",
    "accuracy",
    "accuracy_low",
    "accuracy_high",
    "energy",
    "energy_max",
    "median_isolation_time_s",
    "episodes",
    "ece",
    "log_score",
    "isolations",
    "false_isolations",
)


def episodes_frame(cfg: ActiveConfig, chunks: list[dict[str, Any]]) -> pd.DataFrame:
    """One row per (policy, episode), in policy then seed order, whatever the chunk order."""
    from ...envs import HYPOTHESES

    hyp = np.array(HYPOTHESES, dtype=object)
    parts = []
    for c in sorted(chunks, key=lambda c: (c["policy"], c["lo"])):
        n = len(c["seeds"])
        b = np.asarray(c["belief"], dtype=float)
        truth, dec = np.asarray(c["truth"]), np.asarray(c["decision"])
        iso = np.asarray(c["isolated"])
        d = {
            "policy": [cfg.policies[c["policy"]]] * n,
            "seed": np.asarray(c["seeds"], dtype=np.int64),
            "truth": hyp[truth],
            "decision": hyp[dec],
            "correct": dec == truth,
            "confidence": b[np.arange(n), dec],
            "p_truth": b[np.arange(n), truth],
            "detection_step": c["detection_step"],
            "isolation_step": c["isolation_step"],
            "isolated": np.where(iso >= 0, hyp[np.maximum(iso, 0)], ""),
            "onset_step": c["onset_step"],
            "energy": c["energy"],
            "return": c["returns"],
        }
        d.update({f"belief_{h}": b[:, i] for i, h in enumerate(HYPOTHESES)})
        parts.append(pd.DataFrame(d))
    out = pd.concat(parts, ignore_index=True)
    for k in ("truth", "decision", "isolated"):
        out[k] = out[k].astype(str)
    return out


def _beliefs(g: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    from ...envs import HYPOTHESES

    b = g[[f"belief_{h}" for h in HYPOTHESES]].to_numpy()
    t = g["truth"].map({h: i for i, h in enumerate(HYPOTHESES)}).to_numpy()
    return b, t


def policies_frame(episodes: pd.DataFrame, dt: float = 1e-3) -> pd.DataFrame:
    """Per policy: accuracy with its exact 95 % interval, energy (mean, max), the median time
    from onset to a correct isolation (s), the belief's ECE and log score, isolations."""
    from ...envs import reliability

    rows = []
    for name, g in episodes.groupby("policy", sort=False):
        n, k = len(g), int(g["correct"].sum())
        lo, hi = clopper_pearson(k, n)
        right = g[(g["isolated"] == g["truth"]) & (g["truth"] != "no_fault")]
        delay = (right["isolation_step"] - right["onset_step"]).to_numpy(dtype=float) * dt
        made = g["isolated"] != ""
        rel = reliability(*_beliefs(g))
        rows.append(
            {
                "policy": name,
                "accuracy": k / n,
                "accuracy_low": lo,
                "accuracy_high": hi,
                "energy": float(g["energy"].mean()),
                "energy_max": float(g["energy"].max()),
                "median_isolation_time_s": float(np.median(delay)) if delay.size else math.nan,
                "episodes": n,
                "ece": rel.ece,
                "log_score": rel.log_score,
                "isolations": int(made.sum()),
                "false_isolations": int((made & (g["isolated"] != g["truth"])).sum()),
            }
        )
    return pd.DataFrame(rows, columns=list(POLICY_COLUMNS))


def mcnemar_frame(episodes: pd.DataFrame) -> pd.DataFrame:
    """Exact McNemar test of every pair of policies on their common (paired) episodes."""
    from scipy.stats import binomtest

    names = list(dict.fromkeys(episodes["policy"]))
    right = {p: g.set_index("seed")["correct"] for p, g in episodes.groupby("policy")}
    rows = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            x, y = right[a], right[b].reindex(right[a].index)
            only_a, only_b = int((x & ~y).sum()), int((~x & y).sum())
            p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
            rows.append(
                {
                    "policy_a": a,
                    "policy_b": b,
                    "episodes": len(x),
                    "both_right": int((x & y).sum()),
                    "only_a_right": only_a,
                    "only_b_right": only_b,
                    "both_wrong": int((~x & ~y).sum()),
                    "accuracy_difference": (only_a - only_b) / len(x),
                    "p_value": float(p),
                }
            )
    cols = ["policy_a", "policy_b", "episodes", "both_right", "only_a_right", "only_b_right"]
    return pd.DataFrame(rows, columns=[*cols, "both_wrong", "accuracy_difference", "p_value"])


def confusion_frame(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per policy, every (truth, decision) pair of hypotheses with its episode count."""
    from ...envs import HYPOTHESES

    rows = []
    for name, g in episodes.groupby("policy", sort=False):
        counts = pd.crosstab(g["truth"], g["decision"]).reindex(
            index=list(HYPOTHESES), columns=list(HYPOTHESES), fill_value=0
        )
        m = counts.to_numpy(dtype=np.int64)
        for i, t in enumerate(HYPOTHESES):
            for j, d in enumerate(HYPOTHESES):
                rows.append({"policy": name, "truth": t, "decision": d, "episodes": int(m[i, j])})
    return pd.DataFrame(rows, columns=["policy", "truth", "decision", "episodes"])


def reliability_frame(episodes: pd.DataFrame, bins: int = 10) -> pd.DataFrame:
    """Per policy, the reliability table of the final beliefs (confidence bins)."""
    from ...envs import reliability

    parts = []
    for name, g in episodes.groupby("policy", sort=False):
        t = reliability(*_beliefs(g), bins=bins).table.reset_index(names="confidence_bin")
        t.insert(0, "policy", name)
        parts.append(t)
    return pd.concat(parts, ignore_index=True)
