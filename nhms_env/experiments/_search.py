"""The operating-point search of ``nhms reproduce``: every valve opening of a grid in both
readings of Eq. (40), scored by closeness to the paper (:func:`.paper.score`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from ._analysis import MODES, CaseResult
from .paper import score, simulated_case, validity_ratio

__all__ = ["OperatingPointSearch", "search_operating_point"]


@dataclass(frozen=True)
class OperatingPointSearch:
    """The operating-point search: its table, the chosen pair and the headline runs.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per (valve opening [m], reading, seed) with the run's numbers and score.
    best_xv, best_mode : float, str
        The chosen valve opening [m] and Eq. (40) reading (smallest mean score).
    other_mode, best_other_xv : str, float
        The other reading and its own best valve opening [m].
    head, other : CaseResult
        The first seed's run at ``best_xv`` in the chosen and in the other reading.
    spread : pandas.DataFrame
        Mean and sd over the seeds at the chosen pair.
    """

    table: pd.DataFrame
    best_xv: float
    best_mode: str
    other_mode: str
    best_other_xv: float
    head: CaseResult
    other: CaseResult
    spread: pd.DataFrame


def search_operating_point(vals: list[float], seeds: list[int], bar: Any) -> OperatingPointSearch:
    rows = []
    cases: dict[tuple[float, str, int], CaseResult] = {}
    for xv in vals:
        bar.set_postfix_str(f"x_v = {xv * 1e3:g} mm")
        for (mode, s), r in simulated_case(xv, seeds, MODES).items():
            cases[(xv, mode, s)] = r
            rows.append(
                {"x_v": xv, "mode": mode, "seed": s, **r.numbers, "score": score(r.numbers)}
            )
        bar.update(1)
    search = pd.DataFrame(rows)
    search["validity_ratio"] = search["x_v"].map(lambda v: validity_ratio(v))
    agg = search.groupby(["x_v", "mode"])["score"].mean()
    best_key: Any = agg.idxmin()
    best_xv, best_mode = float(best_key[0]), str(best_key[1])
    other_mode = next(m for m in MODES if m != best_mode)
    best_other_xv: Any = agg.xs(other_mode, level="mode").idxmin()
    sel = search[(search["x_v"] == best_xv) & (search["mode"] == best_mode)]
    return OperatingPointSearch(
        search, best_xv, best_mode, other_mode, float(best_other_xv),
        cases[(best_xv, best_mode, seeds[0])], cases[(best_xv, other_mode, seeds[0])],
        sel.drop(columns=["x_v", "mode", "seed"]).agg(["mean", "std"]),
    )  # fmt: skip
