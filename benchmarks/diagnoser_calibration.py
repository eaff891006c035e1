"""The diagnoser's stop rule and belief, calibrated on training episodes, judged on held-out ones.

Run from the repository root:
      python -m benchmarks.diagnoser_calibration --out out_cal          (about 4 min, 2 cores)
      python -m benchmarks.diagnoser_calibration --per-class 3 --out q  (a minute)

Scenario: the headline cell of ``benchmarks.active_diagnosis`` (full plant mismatch drawn per
episode, onset uniform on [0, 0.5] s, the isolator's nominal model with its nuisance prior).
For each policy, :func:`nhms_env.envs.record_decisions` records training episodes (seeds
disjoint from the benchmark's) and the benchmark's own held-out seeds;
:func:`nhms_env.envs.choose_stop_rule` chooses ``(confidence, min_dwell)`` on the training
episodes so that the one-sided 95 % upper bound of wrong / first isolations is <= alpha; the
held-out episodes then give the realised rate under the default rule (0.95, 20 samples) and
under the calibrated one, with Clopper-Pearson intervals. The final decision and belief do
not depend on the stop rule (it does not feed back), so the accuracy is the same under both.
The final beliefs of the same training episodes fit :func:`nhms_env.envs.fit_belief_map`
(a temperature and a lapse, and the isotonic map of the top belief); the held-out episodes
give the ECE and the log score before and after (:func:`nhms_env.envs.reliability`).

Writes results.md, stop_table.csv (every candidate rule on both sets) and reliability.png
(held-out reliability diagrams: raw, temperature, isotonic) to --out.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks._common import load, machine_header
from benchmarks.active_diagnosis import HEAD, env_kwargs, md, policy_for
from detectors import clopper_pearson
from nhms_env import FaultSampler
from nhms_env.envs import (
    DecisionTrace,
    choose_stop_rule,
    fit_belief_map,
    record_decisions,
    reliability,
)
from nhms_env.envs.design import _stratified_seeds

POLICIES = ("pulsed", "prbs", "sinusoid", "random")
TRAIN_START = 2 * 10**6  #: training seeds start here (the benchmark's start at its --seed)


def _trace(job: tuple[str, float, list[int]]) -> DecisionTrace:
    name, energy, seeds = job
    return record_decisions(env_kwargs(*HEAD), policy_for(name, energy, {}, {}), seeds)


def _held_out_row(name: str, rule: str, c: float, d: int, test: DecisionTrace) -> dict[str, Any]:
    row = test.stop_table([c], [d]).iloc[0]
    m, w = int(row["isolations"]), int(row["wrong_isolations"])
    lo, hi = clopper_pearson(w, m) if m else (float("nan"), float("nan"))
    ep = test.episodes
    acc = float(ep.correct.mean()) if ep is not None else float("nan")
    return {
        "policy": name,
        "rule": rule,
        "confidence": f"{c:.6g}",  # 0.9995 is not 1
        "min_dwell": d,
        "episodes": int(row["episodes"]),
        "isolations": m,
        "wrong": w,
        "wrong_rate": w / m if m else float("nan"),
        "ci_low": lo,
        "ci_high": hi,
        "delay_median_ms": float(row["delay_median_steps"]),
        "final_accuracy": acc,
    }


def _belief_section(policies: list[str], traces: list[DecisionTrace], out: Path) -> list[str]:
    """Fit the belief map on each policy's training episodes; held-out ECE before and after."""
    from matplotlib.figure import Figure

    rows, fig = [], Figure(figsize=(3.2 * len(policies), 9.6))
    axes = fig.subplots(3, len(policies), squeeze=False)
    for i, name in enumerate(policies):
        train, test = traces[2 * i].episodes, traces[2 * i + 1].episodes
        assert train is not None and test is not None
        cal = fit_belief_map(train.belief, train.truth)
        iso = fit_belief_map(train.belief, train.truth, method="isotonic")
        before = reliability(test.belief, test.truth)
        after = reliability(cal.apply(test.belief), test.truth)
        after_iso = reliability(iso.apply(test.belief), test.truth)
        rows.append(
            {
                "policy": name,
                "temperature": cal.temperature,
                "lapse": cal.lapse,
                "ece_raw": before.ece,
                "ece_temperature": after.ece,
                "ece_isotonic": after_iso.ece,
                "log_score_raw": before.log_score,
                "log_score_temperature": after.log_score,
                "log_score_isotonic": after_iso.log_score,
                "accuracy": before.accuracy,
            }
        )
        panels = (("raw", before), ("temperature", after), ("isotonic", after_iso))
        for row, (label, r) in enumerate(panels):
            ax = axes[row, i]
            t = r.table
            ax.plot([0, 1], [0, 1], color="k", lw=0.8)
            ax.scatter(t["confidence"], t["accuracy"], s=20 + 200 * t["n"] / t["n"].max())
            ax.set_title(f"{name}, {label}: ECE {r.ece:.3f}", fontsize="small")
            ax.set_xlim(0, 1.02)
            ax.set_ylim(0, 1.02)
    fig.supxlabel("stated confidence")
    fig.supylabel("observed accuracy")
    fig.savefig(out / "reliability.png", dpi=90)
    text = ["## Held-out final beliefs: raw vs recalibrated (temperature and lapse, or isotonic, "]
    text[0] += "fitted on the training episodes)"
    return [*text, "", md(pd.DataFrame(rows)), ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-class", type=int, default=30, help="episodes per class, each set")
    ap.add_argument("--energy", type=float, default=0.006, help="perturbation energy E")
    ap.add_argument("--alpha", type=float, default=0.05, help="target wrong-isolation rate")
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out_diagnoser_calibration"))
    args = ap.parse_args()
    if args.per_class < 1 or args.workers < 1:
        ap.error("--per-class and --workers must be >= 1")
    policies = [p for p in args.policies.split(",") if p]
    unknown = sorted(set(policies) - set(POLICIES))
    if unknown:
        ap.error(f"--policies: unknown {unknown}; choose from {', '.join(POLICIES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sampler, dt = FaultSampler(), 1e-3
    test_seeds = _stratified_seeds(sampler, dt, args.per_class, args.seed)
    train_seeds = _stratified_seeds(sampler, dt, args.per_class, TRAIN_START + 1000 * args.seed)
    jobs = [(p, args.energy, s) for p in policies for s in (train_seeds, test_seeds)]
    with mp.get_context("spawn").Pool(args.workers) as pool:
        traces = pool.map(_trace, jobs, chunksize=1)
    wall = time.perf_counter() - t0
    rows, tables = [], []
    lines = [
        f"# Isolation stop rule, E = {args.energy:g}, alpha = {args.alpha:g}",
        "",
        f"{len(train_seeds)} training and {len(test_seeds)} held-out episodes per policy "
        f"({args.per_class} per class); wall {wall:.0f} s; {load()}",
        "",
        "```",
        machine_header(),
        "```",
        "",
    ]
    for i, name in enumerate(policies):
        train, test = traces[2 * i], traces[2 * i + 1]
        cal = choose_stop_rule(train, alpha=args.alpha)
        lines += [f"- {name}: {cal.summary()}"]
        rows.append(_held_out_row(name, "default", 0.95, 20, test))
        rows.append(_held_out_row(name, "calibrated", cal.confidence, cal.min_dwell, test))
        for label, tr in (("train", train), ("held-out", test)):
            tables.append(tr.stop_table().assign(policy=name, set=label))
    held = pd.DataFrame(rows)
    pd.concat(tables, ignore_index=True).to_csv(args.out / "stop_table.csv", index=False)
    lines += ["", "## Held-out episodes: default rule vs calibrated rule", "", md(held), ""]
    lines += _belief_section(policies, traces, args.out)
    text = "\n".join(lines)
    (args.out / "results.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
