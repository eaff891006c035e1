"""Active fault diagnosis with resolution: policies at equal energy under plant-model mismatch.

Run:  python benchmarks/active_diagnosis.py --out out_active            (default, ~1 h)
      python benchmarks/active_diagnosis.py --quick --out out_quick     (a few minutes)

Scenario: NHMSActiveDiagnosis-v0, 1 s episodes, the default FaultSampler (7 classes) with
the onset fixed at 0.25 s or uniform on [0, 0.5] s (the plant starts fault-free; the
diagnoser is told nothing), the true plant drawn per episode (`plant_uncertainty`) or offset
by a fixed amount (`PlantUncertainty(offset=...)`). The diagnoser is the same in every cell:
nominal model, nuisance prior c_L 10 %, flow gain 5 %, beta 10 %. Every policy runs the
same stratified seeds (``--per-class`` episodes of each class per cell), so differences are
paired: McNemar's exact test on the discordant pairs.

Policies, compared at equal mean perturbation energy E = mean 0.5 ||a||^2 (normalised
actions): passive (E = 0); random (white Gaussian, sd sqrt(E)); sinusoid (3 Hz valve, 2 Hz
supply, energy split evenly); PRBS (+-sqrt(E), 50-step bits); CEM (two-tone sinusoid at E,
cross-entropy search on disjoint training seeds, scored by the log-belief in the truth);
designed (auxiliary-signal design: the two-tone sinusoid at E maximising the worst-case
nuisance-projected separation of the hypotheses' predicted outputs); SB3 (PPO on the native
vector env through the SB3 adapter, only with the optional extra ``nhms[rl]``; its energy is
its own).

Writes episodes.csv, summary.csv, and results.md (the tables) to --out.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(__file__)]
import pandas as pd  # noqa: E402
from scipy.stats import binomtest  # noqa: E402
from statsmodels.stats.contingency_tables import mcnemar  # noqa: E402

from nhms_env import FaultSampler, PlantUncertainty  # noqa: E402
from nhms_env.envs import (  # noqa: E402
    HYPOTHESES,
    GaussianPolicy,
    PassivePolicy,
    PRBSPolicy,
)
from nhms_env.envs.design import (  # noqa: E402
    _stratified_seeds,
    design_input,
    optimise_cem_energy,
    sinusoid_at,
)
from nhms_env.envs.evaluation import EpisodeBatch, run_episodes  # noqa: E402

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
NUISANCE = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}
MISMATCH: dict[str, Any] = {
    "none": None,
    "cL+5%": PlantUncertainty(offset={"cL": 0.05}),
    "cL-5%": PlantUncertainty(offset={"cL": -0.05}),
    "cL+10%": PlantUncertainty(offset={"cL": 0.10}),
    "cL-10%": PlantUncertainty(offset={"cL": -0.10}),
    "flow+5%": PlantUncertainty(offset={"flow_gain": 0.05}),
    "flow-5%": PlantUncertainty(offset={"flow_gain": -0.05}),
    "beta+10%": PlantUncertainty(offset={"beta": 0.10}),
    "beta-10%": PlantUncertainty(offset={"beta": -0.10}),
    "all (random)": PlantUncertainty(std=FULL),
}
ONSETS = {"fixed 0.25 s": 0.25, "random U(0, 0.5) s": (0.0, 0.5)}
HEAD = ("all (random)", "random U(0, 0.5) s")


def env_kwargs(mismatch: str, onset: str, scale: float = 1.0) -> dict[str, Any]:
    from nhms_env.envs import DEFAULT_MAGNITUDES

    mags = {}
    for k, (lo, hi) in DEFAULT_MAGNITUDES.items():
        if k == "friction" or k == "valve_actuator":  # multipliers: scale the deviation
            mags[k] = (1 + scale * (lo - 1), 1 + scale * (hi - 1))
        else:
            mags[k] = (scale * lo, scale * hi)
    return {
        "fault_sampler": FaultSampler(onset=ONSETS[onset], magnitudes=mags),
        "plant_uncertainty": MISMATCH[mismatch],
        "isolator_nuisance": NUISANCE,
    }


def policy_for(name: str, energy: float, designed: dict, cem: dict) -> Any:
    if name == "passive":
        return PassivePolicy()
    if name == "random":
        return GaussianPolicy(math.sqrt(energy))
    if name == "sinusoid":
        return sinusoid_at(energy, 0.5, (3.0, 2.0))
    if name == "prbs":
        return PRBSPolicy(min(1.0, math.sqrt(energy)), 50)
    if name == "designed":
        return designed[energy]
    if name == "cem":
        return cem[energy]
    raise ValueError(name)


def _job(args: tuple) -> pd.DataFrame:
    cell, policy_name, energy, scale, policy, seeds = args
    r: EpisodeBatch = run_episodes(env_kwargs(cell[0], cell[1], scale=scale), policy, seeds)
    df = r.to_frame()
    df["mismatch"], df["onset"] = cell
    df["policy"], df["budget"], df["scale"] = policy_name, energy, scale
    df["p_truth"] = r.belief[np.arange(len(seeds)), r.truth]
    return df


def ci(k: int, n: int) -> tuple[float, float]:
    r = binomtest(k, n).proportion_ci(0.95, method="exact")
    return float(r.low), float(r.high)


def reliability(df: pd.DataFrame, bins: int = 10) -> tuple[pd.DataFrame, float]:
    """Reliability table (confidence bins: count, mean confidence, accuracy) and the ECE."""
    edges = np.linspace(1.0 / len(HYPOTHESES), 1.0, bins + 1)
    i = np.clip(np.digitize(df["confidence"], edges[1:-1]), 0, bins - 1)
    g = df.assign(bin=i).groupby("bin")
    t = pd.DataFrame(
        {"n": g.size(), "confidence": g["confidence"].mean(), "accuracy": g["correct"].mean()}
    )
    t.index = [f"[{edges[j]:.2f}, {edges[j + 1]:.2f})" for j in t.index]
    ece = float((t["n"] * (t["confidence"] - t["accuracy"]).abs()).sum() / len(df))
    return t, ece


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    rows = []
    keys = ["mismatch", "onset", "scale", "budget", "policy"]
    for key, g in df.groupby(keys, sort=False):
        n, k = len(g), int(g["correct"].sum())
        lo, hi = ci(k, n)
        iso = g[(g["isolated"] == g["truth"]) & (g["truth"] != "no_fault")]
        delay = (iso["isolation_step"] - iso["onset_step"]).astype(float)
        made = int((g["isolated"] != "").sum())
        wrong = int(((g["isolated"] != "") & (g["isolated"] != g["truth"])).sum())
        _, ece = reliability(g)
        rows.append(
            dict(zip(keys, key, strict=True))
            | {
                "episodes": n,
                "accuracy": k / n,
                "ci_low": lo,
                "ci_high": hi,
                "ece": ece,
                "log_score": float(np.log(np.maximum(g["p_truth"], 1e-6)).mean()),
                "isolations": made,
                "false_isolations": wrong,
                "delay_median_ms": float(delay.median()) if len(delay) else math.nan,
                "delay_p90_ms": float(delay.quantile(0.9)) if len(delay) else math.nan,
                "energy": float(g["energy"].mean()),
            }
        )
    return pd.DataFrame(rows)


def mcnemar_table(df: pd.DataFrame, ref: str) -> pd.DataFrame:
    """Exact McNemar tests of policy ``ref`` against every other on the same episodes."""
    out = []
    a = df[df["policy"] == ref].set_index("seed")["correct"]
    for name, g in df.groupby("policy", sort=False):
        if name == ref:
            continue
        b = g.set_index("seed")["correct"].reindex(a.index)
        t = [[int((a & b).sum()), int((a & ~b).sum())], [int((~a & b).sum()), int((~a & ~b).sum())]]
        p = mcnemar(t, exact=True).pvalue
        out.append(
            {"policy": name, f"{ref} only right": t[0][1], "other only right": t[1][0], "p": p}
        )
    return pd.DataFrame(out)


def md(df: pd.DataFrame, floatfmt: str = ".3g") -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = [format(v, floatfmt) if isinstance(v, float) else str(v) for v in r]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few episodes, to check it works")
    ap.add_argument("--per-class", type=int, default=None, help="episodes per class per cell")
    ap.add_argument(
        "--grid-per-class",
        type=int,
        default=None,
        help="episodes per class in the mismatch grid and magnitude cells (default --per-class)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cem-iterations", type=int, default=4)
    ap.add_argument("--cem-population", type=int, default=8)
    ap.add_argument("--cem-per-hypothesis", type=int, default=3)
    ap.add_argument("--sb3-steps", type=int, default=100_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out_active_diagnosis"))
    args = ap.parse_args()
    per = args.per_class or (2 if args.quick else 30)
    if per < 1 or args.workers < 1:
        raise SystemExit("--per-class and --workers must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    e_main = 0.01
    energies = [e_main] if args.quick else [0.0025, e_main, 0.04]
    cells = [HEAD] if args.quick else [(m, o) for m in MISMATCH for o in ONSETS]
    if args.quick:
        cells += [("none", "fixed 0.25 s")]
    seeds = _stratified_seeds(FaultSampler(), 1e-3, per, args.seed)
    grid_seeds = _stratified_seeds(FaultSampler(), 1e-3, args.grid_per_class or per, args.seed)
    designed = {e: design_input(e, nuisance=NUISANCE).policy for e in energies}
    print(f"designed inputs: { {e: (p.amplitude, p.frequency) for e, p in designed.items()} }")
    t1 = time.perf_counter()
    cem_kw = (
        dict(iterations=1, population=2, per_hypothesis=1)
        if args.quick
        else {
            "iterations": args.cem_iterations,
            "population": args.cem_population,
            "per_hypothesis": args.cem_per_hypothesis,
        }
    )
    cem_res = optimise_cem_energy(env_kwargs(*HEAD), e_main, seed=args.seed, **cem_kw)
    cem = {e_main: cem_res.policy}
    print(f"{cem_res.summary()} ({time.perf_counter() - t1:.0f} s)")
    jobs = []
    chunk = max(1, len(seeds) // (2 * args.workers))

    def add(cell: tuple, name: str, e: float, scale: float = 1.0, grid: bool = False) -> None:
        pol = policy_for(name, e, designed, cem)
        ss = grid_seeds if grid else seeds
        for i in range(0, len(ss), chunk):
            jobs.append((cell, name, e, scale, pol, ss[i : i + chunk]))

    for name in ("passive", "random", "sinusoid", "prbs", "cem", "designed"):
        add(HEAD, name, 0.0 if name == "passive" else e_main)
    for e in energies:
        if e != e_main:
            for name in ("random", "sinusoid", "prbs", "designed"):
                add(HEAD, name, e)
    for cell in cells:
        if cell != HEAD:
            for name in ("random", "designed"):
                add(cell, name, e_main, grid=True)
    for scale in [] if args.quick else [0.5, 0.25]:
        for name in ("random", "designed"):
            add(HEAD, name, e_main, scale, grid=True)
    ctx = mp.get_context("spawn")  # a forked numba/OpenMP parent is not safe to copy
    with ctx.Pool(args.workers) as pool:
        parts = pool.map(_job, jobs, chunksize=1)
    df = pd.concat(parts, ignore_index=True)
    sb3_note = run_sb3(df, seeds, args)
    if sb3_note.startswith("SB3 skipped"):
        print(sb3_note)
    else:
        df = pd.concat([df, pd.read_csv(args.out / "sb3_episodes.csv")], ignore_index=True)
    df.to_csv(args.out / "episodes.csv", index=False)
    summ = summarise(df)
    summ.to_csv(args.out / "summary.csv", index=False)
    write_report(df, summ, args, time.perf_counter() - t0, sb3_note)


def run_sb3(df: pd.DataFrame, seeds: list[int], args: argparse.Namespace) -> str:
    """Train and evaluate the SB3 agent on the headline cell (skipped without nhms[rl])."""
    try:
        from nhms_env.envs.sb3 import evaluate_sb3_policy, train_ppo
    except ImportError as exc:
        return f"SB3 skipped: {exc} (install the optional extra: pip install 'nhms[rl]')"
    steps = 1_024 if args.quick else args.sb3_steps
    t = time.perf_counter()
    model = train_ppo(env_kwargs(*HEAD), total_timesteps=steps, seed=args.seed, num_envs=16)
    r = evaluate_sb3_policy(model, env_kwargs(*HEAD), seeds)
    d = r.to_frame()
    d["mismatch"], d["onset"] = HEAD
    d["policy"], d["budget"], d["scale"] = "sb3-ppo", float(r.energy.mean()), 1.0
    d["p_truth"] = r.belief[np.arange(len(seeds)), r.truth]
    d.to_csv(args.out / "sb3_episodes.csv", index=False)
    return f"SB3 PPO: {steps} training steps in {time.perf_counter() - t:.0f} s"


def write_report(
    df: pd.DataFrame, summ: pd.DataFrame, args: argparse.Namespace, wall: float, sb3: str
) -> None:
    out = [f"wall {wall:.0f} s; {len(df)} episodes; {sb3}", ""]
    head = df[(df["mismatch"] == HEAD[0]) & (df["onset"] == HEAD[1]) & (df["scale"] == 1.0)]
    main_e = head[head["budget"].isin([0.0, 0.01]) | (head["policy"] == "sb3-ppo")]
    cols = ["policy", "budget", "energy", "accuracy", "ci_low", "ci_high", "ece", "log_score"]
    cols += ["isolations", "false_isolations", "delay_median_ms", "delay_p90_ms"]
    s = summ[(summ["mismatch"] == HEAD[0]) & (summ["onset"] == HEAD[1]) & (summ["scale"] == 1.0)]
    out += ["## Headline cell: full mismatch, random onset", "", md(s[cols]), ""]
    best = s[s["budget"] == 0.01].sort_values("accuracy").iloc[-1]["policy"]
    out += [f"### McNemar (exact), {best} vs the others at E = 0.01", ""]
    out += [
        md(mcnemar_table(main_e[main_e["budget"].isin([0.01]) | (main_e["policy"] != best)], best)),
        "",
    ]
    for name, g in main_e.groupby("policy", sort=False):
        t, ece = reliability(g)
        out += [
            f"### Reliability, {name} (ECE {ece:.3f})",
            "",
            md(t.reset_index(names="confidence bin")),
            "",
        ]
        conf = pd.crosstab(g["truth"], g["decision"]).reindex(
            index=list(HYPOTHESES), columns=list(HYPOTHESES), fill_value=0
        )
        out += [f"### Confusion, {name} (rows truth, columns decision)", ""]
        out += [md(conf.rename(columns=lambda c: c[:8]).reset_index(names="truth")), ""]
    grid = summ[(summ["scale"] == 1.0) & (summ["budget"] == 0.01)]
    piv = grid.pivot_table(index=["mismatch", "onset"], columns="policy", values="accuracy")
    out += ["## Mismatch x onset grid, accuracy at E = 0.01", "", md(piv.reset_index()), ""]
    curve = s.pivot_table(index="budget", columns="policy", values="accuracy")
    out += ["## Accuracy vs energy (headline cell)", "", md(curve.reset_index()), ""]
    small = summ[(summ["mismatch"] == HEAD[0]) & (summ["onset"] == HEAD[1])]
    small = small[small["budget"] == 0.01].pivot_table(
        index="scale", columns="policy", values="accuracy"
    )
    out += ["## Fault magnitude scale (headline cell, E = 0.01)", "", md(small.reset_index()), ""]
    text = "\n".join(out)
    (args.out / "results.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
