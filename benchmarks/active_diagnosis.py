"""Active vs passive fault diagnosis on NHMSActiveDiagnosis-v0 (issue 5, section 4).

Run:  python benchmarks/active_diagnosis.py --episodes 42 --seed 0 --out out_active

Every policy runs the same seeded episodes (evaluation seeds S .. S+N-1; the CEM policy is
trained on disjoint seeds 10**6 + ...). Scenario per episode: the env's default FaultSampler
(uniform over the 7 hypotheses, fault present from t = 0, 1 s horizon). Metrics:

* accuracy: final most-probable hypothesis == truth, with a 95% Clopper-Pearson interval;
* time to isolate: first step at which, after CUSUM detection, a fault hypothesis has held
  belief >= 0.95 for min_dwell (20) samples (median and 90th percentile over episodes whose
  first isolation is correct);
* false isolations: episodes whose first isolation names a wrong hypothesis (for no-fault
  episodes: any isolation); the rate is per isolation made, with a 95% interval;
* energy: mean per-step 0.5 ||a||^2 of the normalised perturbation.

Writes episodes.csv, summary.csv, per_hypothesis.csv, confusion.csv and accuracy.png to --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(__file__)]
import pandas as pd  # noqa: E402
from scipy.stats import binomtest  # noqa: E402

from nhms_env.envs import (  # noqa: E402
    HYPOTHESES,
    NHMSActiveDiagnosisEnv,
    PassivePolicy,
    PRBSPolicy,
    SinusoidPolicy,
    optimise_cem,
    run_episode,
)


def ci(k: int, n: int) -> tuple[float, float]:
    r = binomtest(k, n).proportion_ci(0.95, method="exact")
    return float(r.low), float(r.high)


def evaluate(name: str, policy, seeds: list[int]) -> list[dict]:
    env = NHMSActiveDiagnosisEnv()
    rows = []
    for s in seeds:
        out = run_episode(env, policy, s)
        info = out["info"]
        truth = info["true_hypothesis"]
        iso = info["isolated"]
        rows.append(
            {
                "policy": name,
                "seed": s,
                "truth": truth,
                "decision": info["decision"],
                "correct": info["decision"] == truth,
                "isolated": iso if iso is not None else "",
                "isolation_step": info["isolation_step"],
                "false_isolation": iso is not None and iso != truth,
                "energy": out["energy"],
                "return": out["return"],
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=42)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("out_active_diagnosis"))
    ap.add_argument("--cem-iterations", type=int, default=5)
    ap.add_argument("--cem-population", type=int, default=8)
    ap.add_argument("--cem-per-hypothesis", type=int, default=1)
    args = ap.parse_args()
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cem = optimise_cem(
        NHMSActiveDiagnosisEnv,
        iterations=args.cem_iterations,
        population=args.cem_population,
        per_hypothesis=args.cem_per_hypothesis,
        seed=args.seed,
    )
    t_cem = time.perf_counter() - t0
    p = cem.policy
    print(
        f"CEM ({t_cem:.0f} s, {len(cem.seeds)} training scenarios): amplitudes "
        f"{np.round(p._a, 2).tolist()}, frequencies {np.round(p._f, 2).tolist()} Hz, "
        f"best training return {cem.history[-1, 1]:.2f}; "
        f"(best, elite mean) per iteration {np.round(cem.history[:, 1:], 2).tolist()}"
    )
    policies = {
        "passive": PassivePolicy(),
        "sinusoid": SinusoidPolicy(1.0, (3.0, 2.0)),
        "prbs": PRBSPolicy(1.0, 50),
        "cem": p,
    }
    env = NHMSActiveDiagnosisEnv()
    for name in ("passive", "sinusoid", "prbs"):
        tr = np.mean([run_episode(env, policies[name], s)["return"] for s in cem.seeds])
        print(f"  {name} on the CEM training scenarios: mean return {tr:.2f}")
    seeds = list(range(args.seed, args.seed + args.episodes))
    rows = []
    for name, pol in policies.items():
        rows += evaluate(name, pol, seeds)
    df = pd.DataFrame(rows)
    df.to_csv(args.out / "episodes.csv", index=False)
    summ = []
    for pname, g in df.groupby("policy", sort=False):
        n = len(g)
        k = int(g["correct"].sum())
        lo, hi = ci(k, n)
        ok = g[(g["isolated"] == g["truth"]) & (g["truth"] != "no_fault")]
        made = int((g["isolated"] != "").sum())
        fi = int(g["false_isolation"].sum())
        filo, fihi = ci(fi, made) if made else (float("nan"), float("nan"))
        summ.append(
            {
                "policy": pname,
                "episodes": n,
                "accuracy": k / n,
                "acc_ci_low": lo,
                "acc_ci_high": hi,
                "median_time_to_isolate_s": float(ok["isolation_step"].median()) * 1e-3
                if len(ok)
                else float("nan"),
                "isolations": made,
                "correct_isolations": len(ok),
                "false_isolations": fi,
                "false_rate_ci_low": filo,
                "false_rate_ci_high": fihi,
                "p90_time_to_isolate_s": float(ok["isolation_step"].quantile(0.9)) * 1e-3
                if len(ok)
                else float("nan"),
                "energy": float(g["energy"].mean()),
                "mean_return": float(g["return"].mean()),
            }
        )
    sdf = pd.DataFrame(summ)
    sdf.to_csv(args.out / "summary.csv", index=False)
    per = df.pivot_table(index="truth", columns="policy", values="correct", aggfunc="mean")
    counts = df[df.policy == "passive"].groupby("truth").size()
    per = per.reindex([h for h in HYPOTHESES if h in per.index])[list(policies)]
    per["episodes"] = counts
    per.to_csv(args.out / "per_hypothesis.csv")
    conf = pd.crosstab([df["policy"], df["truth"]], df["decision"]).reindex(
        columns=list(HYPOTHESES), fill_value=0
    )
    conf.to_csv(args.out / "confusion.csv")
    pd.set_option("display.width", 140)
    print()
    print(sdf.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print()
    print("accuracy per true hypothesis:")
    print(per.to_string(float_format=lambda v: f"{v:.2f}"))
    print()
    print("confusion (rows: policy, truth; columns: final decision):")
    print(conf.rename(columns=lambda c: c[:8]).to_string())
    base = sdf.set_index("policy").loc["passive"]
    print()
    for name in ("sinusoid", "prbs", "cem"):
        r = sdf.set_index("policy").loc[name]
        d = r["accuracy"] - base["accuracy"]
        better = [h for h in per.index if per.loc[h, name] > per.loc[h, "passive"]]
        worse = [h for h in per.index if per.loc[h, name] < per.loc[h, "passive"]]
        sep = (
            "(intervals do not overlap)"
            if r["acc_ci_low"] > base["acc_ci_high"]
            else ("(intervals overlap)")
        )
        print(
            f"{name}: accuracy {r['accuracy']:.2f} [{r['acc_ci_low']:.2f}, {r['acc_ci_high']:.2f}]"
            f" vs passive {base['accuracy']:.2f} [{base['acc_ci_low']:.2f}, "
            f"{base['acc_ci_high']:.2f}]: {d:+.2f} {sep}; better on {better or 'none'}, "
            f"worse on {worse or 'none'}; energy {r['energy']:.3f}"
        )
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    w = 0.8 / len(policies)
    x = np.arange(len(per.index))
    for j, name in enumerate(policies):
        ax.bar(x + j * w, per[name].to_numpy(), w, label=name)
    ax.set_xticks(x + 0.4 - w / 2, [h.replace("_", "\n") for h in per.index], fontsize=8)
    ax.set_ylabel("isolation accuracy")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(f"NHMSActiveDiagnosis-v0, {args.episodes} episodes per policy, seed {args.seed}")
    fig.savefig(args.out / "accuracy.png", dpi=100)
    print(
        f"\nwrote {args.out}/episodes.csv, summary.csv, per_hypothesis.csv, accuracy.png "
        f"({time.perf_counter() - t0:.0f} s total)"
    )


if __name__ == "__main__":
    main()
