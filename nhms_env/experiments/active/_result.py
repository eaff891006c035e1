""":class:`ActiveResult`: the tables of a policy comparison, its figures and its files."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._config import ActiveConfig

__all__ = ["ActiveResult"]

_TABLES = ("policies", "episodes", "mcnemar", "confusion", "reliability")


@dataclass(frozen=True)
class ActiveResult:
    """Outcome of :func:`run_active`.

    Attributes
    ----------
    config : ActiveConfig
    episodes : DataFrame
        One row per (policy, episode): truth, decision, beliefs, steps, energy, return.
    policies : DataFrame
        One row per policy (columns :data:`POLICY_COLUMNS`).
    mcnemar, confusion, reliability : DataFrame
        Exact McNemar tests of every pair on the same episodes; per policy the (truth,
        decision) counts and the reliability table of the final beliefs.
    elapsed : float
        Wall time, s.
    """

    config: ActiveConfig
    episodes: pd.DataFrame
    policies: pd.DataFrame
    mcnemar: pd.DataFrame
    confusion: pd.DataFrame
    reliability: pd.DataFrame
    elapsed: float

    def to_frame(self, name: str = "policies") -> pd.DataFrame:
        """One of the tables: ``policies``, ``episodes``, ``mcnemar``, ``confusion``,
        ``reliability`` (a copy)."""
        if name not in _TABLES:
            raise ValueError(f"name must be one of {_TABLES}, got {name!r}")
        return getattr(self, name).copy()

    def summary(self) -> str:
        """The policies table as text."""
        c = self.config
        head = (
            f"{len(self.episodes) // max(1, len(c.policies))} paired episodes per policy "
            f"({c.episodes_per_class} per class), energy budget {c.energy:g}"
        )
        lines = [head]
        for r in self.policies.itertuples(index=False):
            lines.append(
                f"  {r.policy:<24} accuracy {r.accuracy:.3f} [{r.accuracy_low:.3f}, "
                f"{r.accuracy_high:.3f}]  energy {r.energy:.4g} (max {r.energy_max:.4g})  "
                f"median isolation {r.median_isolation_time_s:.3f} s"
            )
        return "\n".join(lines)

    def plot_accuracy(self) -> Any:
        """Accuracy of every policy with its exact 95 % interval."""
        from matplotlib.figure import Figure

        p = self.policies
        fig = Figure(figsize=(max(4.0, 1.1 * len(p) + 2), 3.4), layout="constrained")
        ax = fig.subplots()
        x = np.arange(len(p))
        err = np.vstack([p["accuracy"] - p["accuracy_low"], p["accuracy_high"] - p["accuracy"]])
        ax.errorbar(x, p["accuracy"], yerr=err, fmt="o", capsize=4)
        ax.set_xticks(x, p["policy"], rotation=20, fontsize=8)
        ax.set_ylabel("accuracy (95 % exact interval)")
        ax.set_title(f"energy budget {self.config.energy:g}", fontsize=9)
        return fig

    def plot_confusion(self) -> Any:
        """Row-normalised confusion matrix of every policy (rows truth, columns decision)."""
        from matplotlib.figure import Figure

        from ...envs import HYPOTHESES

        names = list(self.policies["policy"])
        ncol = min(3, len(names))
        nrow = math.ceil(len(names) / ncol)
        fig = Figure(figsize=(3.6 * ncol, 3.4 * nrow), layout="constrained")
        axs = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
        k = len(HYPOTHESES)
        for ax, name in zip(axs, names, strict=False):
            m = self.confusion[self.confusion["policy"] == name]["episodes"].to_numpy(float)
            m = m.reshape(k, k)
            m = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
            ax.imshow(m, vmin=0, vmax=1, cmap="Blues")
            ax.set_xticks(range(k), [h[:6] for h in HYPOTHESES], rotation=90, fontsize=6)
            ax.set_yticks(range(k), [h[:6] for h in HYPOTHESES], fontsize=6)
            ax.set_title(name, fontsize=8)
        for ax in axs[len(names) :]:
            ax.set_visible(False)
        return fig

    def plot_reliability(self) -> Any:
        """Reliability diagram: accuracy against stated confidence per policy."""
        from matplotlib.figure import Figure

        fig = Figure(figsize=(4.4, 3.6), layout="constrained")
        ax = fig.subplots()
        for name, g in self.reliability.groupby("policy", sort=False):
            ax.plot(g["confidence"], g["accuracy"], ".-", label=name)
        ax.plot([0, 1], [0, 1], color="0.6", lw=0.8)
        ax.set_xlabel("confidence of the final belief")
        ax.set_ylabel("accuracy")
        ax.legend(fontsize=7)
        return fig

    def write(self, directory: str | Path) -> None:
        """Every table as CSV and Parquet, the figures, ``summary.txt`` and ``README.md``."""
        d = Path(directory)
        for name in _TABLES:
            frame = self.to_frame(name)
            frame.to_csv(d / f"{name}.csv", index=False)
            frame.to_parquet(d / f"{name}.parquet", index=False)
        self.plot_accuracy().savefig(d / "accuracy.png", dpi=100)
        self.plot_confusion().savefig(d / "confusion.png", dpi=100)
        self.plot_reliability().savefig(d / "reliability.png", dpi=100)
        (d / "summary.txt").write_text(self.summary() + "\n")
        (d / "README.md").write_text(self.readme())

    def readme(self) -> str:
        """The output directory's ``README.md``: what was run and what each file holds."""
        settings = json.dumps(self.config.describe(), indent=2)
        best = self.policies.sort_values("accuracy", kind="stable").iloc[-1]["policy"]
        return f"""# nhms active: perturbation policies at equal energy

{self.summary()}

Wall time {self.elapsed:.1f} s. Most accurate: `{best}`.

Every policy ran the same stratified episodes (the same seeds: the same fault, onset, true
plant and noise), within the energy budget (mean 0.5 ||a||^2 of the normalised action over
the episode; an action that would overspend is scaled down to what is left, then zero).
Accuracy intervals are exact (Clopper-Pearson) 95 % intervals; pairs of policies are compared
by McNemar's exact test on their discordant episodes. The median isolation time is from the
fault's onset to a correct isolation, over the faulty episodes isolated correctly.

| file | contents |
|---|---|
| `policies.csv` / `.parquet` | per policy: accuracy and interval, energy (mean, max), |
| | median isolation time, episodes, ECE, log score, isolations |
| `episodes.csv` / `.parquet` | per policy and episode: seed, truth, decision, beliefs, energy |
| `mcnemar.csv` / `.parquet` | every pair: discordant counts, accuracy difference, p-value |
| `confusion.csv` / `.parquet` | per policy: episodes per (truth, decision) |
| `reliability.csv` / `.parquet` | per policy: confidence bins of the final belief |
| `accuracy.png`, `confusion.png`, `reliability.png` | the figures |
| `summary.txt` | the summary above |

## Settings

```json
{settings}
```
"""
