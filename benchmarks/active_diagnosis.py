"""Active fault diagnosis with resolution: policies at equal energy under plant-model mismatch.

Run from the repository root:
      python -m benchmarks.active_diagnosis --out out_active            (default, ~1 h)
      python -m benchmarks.active_diagnosis --quick --out out_quick     (a few minutes)
      python -m benchmarks.active_diagnosis --headline-only --energies 0.0025,0.005 \
          --main-energy 0.005 --cem-iterations 0 --sb3-steps 0     (headline cell only)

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
nuisance-projected separation of the hypotheses' predicted outputs); pulsed (half of E in
one 5-step pulse on both channels at 0.6 s, after the latest onset, to reach friction's
breakaway; the other half in a PRBS carrier: `nhms_env.envs.pulsed_at`); SB3 (PPO on the native
vector env through the SB3 adapter, only with the optional extra ``nhms[rl]``; its energy is
its own).

Writes episodes.csv, summary.csv, and results.md (the tables) to --out.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from statsmodels.stats.contingency_tables import mcnemar

from detectors import clopper_pearson
from nhms_env import FaultSampler, PlantUncertainty
from nhms_env.envs import HYPOTHESES, make_policy, stratified_seeds
from nhms_env.envs.belief_calibration import _binned
from nhms_env.envs.design import optimise_cem_energy
from nhms_env.envs.evaluation import EpisodeBatch, run_episodes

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
    return {
        "fault_sampler": FaultSampler(onset=ONSETS[onset], magnitude_scale=scale),
        "plant_uncertainty": MISMATCH[mismatch],
        "isolator_nuisance": NUISANCE,
    }


def policy_for(name: str, energy: float, designed: dict, cem: dict) -> Any:
    """The built-in policies through the registry (``nhms active``'s); CEM is this script's."""
    if name == "designed":
        return designed[energy]
    if name == "cem":
        return cem[energy]
    return make_policy(name, energy=energy)


def _job(args: tuple) -> pd.DataFrame:
    cell, policy_name, energy, scale, policy, seeds = args
    r: EpisodeBatch = run_episodes(env_kwargs(cell[0], cell[1], scale=scale), policy, seeds)
    df = r.to_frame()
    df["mismatch"], df["onset"] = cell
    df["policy"], df["budget"], df["scale"] = policy_name, energy, scale
    df["p_truth"] = r.belief[np.arange(len(seeds)), r.truth]
    return df


def reliability(df: pd.DataFrame, bins: int = 10) -> tuple[pd.DataFrame, float]:
    """Reliability table (confidence bins: count, mean confidence, accuracy) and the ECE, as
    :func:`nhms_env.envs.reliability` computes them from the episodes' decisions."""
    return _binned(df["confidence"].to_numpy(), df["correct"].to_numpy(), len(HYPOTHESES), bins)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    rows = []
    keys = ["mismatch", "onset", "scale", "budget", "policy"]
    for key, g in df.groupby(keys, sort=False):
        n, k = len(g), int(g["correct"].sum())
        lo, hi = clopper_pearson(k, n)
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


PERTURBING = ("random", "sinusoid", "prbs", "designed", "pulsed")


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few episodes, to check it works")
    ap.add_argument("--per-class", type=int, default=None, help="episodes per class per cell")
    ap.add_argument(
        "--grid-per-class",
        type=int,
        default=None,
        help="episodes per class in the mismatch grid and magnitude cells (default --per-class)",
    )
    ap.add_argument(
        "--headline-only",
        action="store_true",
        help="only the headline cell (full mismatch, random onset) and its energy curve",
    )
    ap.add_argument(
        "--energies",
        type=str,
        default=None,
        help="comma-separated energy budgets of the curve (default 0.0025,0.01,0.04)",
    )
    ap.add_argument(
        "--main-energy",
        type=float,
        default=0.01,
        help="energy of the CEM search, the grid, and the reliability tables (default 0.01)",
    )
    ap.add_argument(
        "--policies",
        type=str,
        default=",".join(PERTURBING),
        help=f"comma-separated perturbing policies of the curve (default {','.join(PERTURBING)})",
    )
    ap.add_argument(
        "--no-passive",
        action="store_true",
        help="skip the passive baseline (an extra energy point for a run that has it)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cem-iterations", type=int, default=4, help="0 skips CEM")
    ap.add_argument("--cem-population", type=int, default=8)
    ap.add_argument("--cem-per-hypothesis", type=int, default=3)
    ap.add_argument("--sb3-steps", type=int, default=100_000, help="0 skips SB3")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out_active_diagnosis"))
    ap.add_argument(
        "--from-episodes",
        type=Path,
        default=None,
        help="run nothing: write the tables from an episodes CSV of an earlier run",
    )
    args = ap.parse_args()
    args.per = args.per_class or (2 if args.quick else 30)
    if args.per < 1 or args.workers < 1:
        ap.error("--per-class and --workers must be >= 1")
    try:
        energies = [float(e) for e in args.energies.split(",")] if args.energies else None
    except ValueError:
        ap.error(f"--energies must be comma-separated numbers, got {args.energies!r}")
    if energies is None:
        energies = [args.main_energy] if args.quick else [0.0025, args.main_energy, 0.04]
    if not all(math.isfinite(e) and e > 0 for e in [*energies, args.main_energy]):
        ap.error("--energies and --main-energy must be positive numbers")
    args.energy_list = sorted(set(energies) | {args.main_energy})
    args.policy_list = tuple(p for p in args.policies.split(",") if p)
    unknown = sorted(set(args.policy_list) - set(PERTURBING))
    if unknown:
        ap.error(f"--policies: unknown {unknown}; choose from {', '.join(PERTURBING)}")
    return args


def main() -> None:
    args = parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.from_episodes is not None:
        df = pd.read_csv(args.from_episodes, keep_default_na=False, na_values=[""])
        df["isolated"] = df["isolated"].fillna("")
        write_report(df, summarise(df), args, 0.0, f"tables from {args.from_episodes}")
        return
    e_main, energies = args.main_energy, args.energy_list
    if args.headline_only:
        cells = [HEAD]
    elif args.quick:
        cells = [HEAD, ("none", "fixed 0.25 s")]
    else:
        cells = [(m, o) for m in MISMATCH for o in ONSETS]
    seeds = stratified_seeds(FaultSampler(), args.per, args.seed)
    grid_seeds = stratified_seeds(FaultSampler(), args.grid_per_class or args.per, args.seed)
    designed = {e: make_policy("designed", energy=e) for e in energies}
    print(f"designed inputs: { {e: (p.amplitude, p.frequency) for e, p in designed.items()} }")
    cem = run_cem(args, e_main)
    jobs = []
    chunk = max(1, len(seeds) // (2 * args.workers))

    def add(cell: tuple, name: str, e: float, scale: float = 1.0, grid: bool = False) -> None:
        pol = policy_for(name, e, designed, cem)
        ss = grid_seeds if grid else seeds
        for i in range(0, len(ss), chunk):
            jobs.append((cell, name, e, scale, pol, ss[i : i + chunk]))

    if not args.no_passive:
        add(HEAD, "passive", 0.0)
    for e in energies:
        for name in args.policy_list + (("cem",) if e in cem else ()):
            add(HEAD, name, e)
    for cell in cells:
        if cell != HEAD:
            for name in ("random", "designed", "pulsed"):
                add(cell, name, e_main, grid=True)
    for scale in [] if (args.quick or args.headline_only) else [0.5, 0.25]:
        for name in ("random", "designed", "pulsed"):
            add(HEAD, name, e_main, scale, grid=True)
    df = run_jobs(jobs, args, t0)
    sb3_note = run_sb3(df, seeds, args)
    if sb3_note.startswith("SB3 skipped"):
        print(sb3_note)
    else:
        df = pd.concat([df, pd.read_csv(args.out / "sb3_episodes.csv")], ignore_index=True)
    df.to_csv(args.out / "episodes.csv", index=False)
    summ = summarise(df)
    summ.to_csv(args.out / "summary.csv", index=False)
    write_report(df, summ, args, time.perf_counter() - t0, sb3_note)


def run_jobs(jobs: list[tuple], args: argparse.Namespace, t0: float) -> pd.DataFrame:
    """Run the jobs in the order given; every finished job is appended to
    ``episodes.partial.csv`` at once, so an interrupted run keeps what it measured
    (``--from-episodes`` reports from it)."""
    partial = args.out / "episodes.partial.csv"
    partial.unlink(missing_ok=True)
    parts = []
    ctx = mp.get_context("spawn")  # a forked numba/OpenMP parent is not safe to copy
    with ctx.Pool(args.workers) as pool:
        for i, part in enumerate(pool.imap(_job, jobs, chunksize=1)):
            part.to_csv(partial, mode="a", header=i == 0, index=False)
            parts.append(part)
            print(f"job {i + 1}/{len(jobs)} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    return pd.concat(parts, ignore_index=True)


def run_cem(args: argparse.Namespace, e_main: float) -> dict[float, Any]:
    """The CEM-optimised sinusoid at ``e_main`` ({} when ``--cem-iterations 0``)."""
    if args.cem_iterations == 0:
        print("CEM skipped (--cem-iterations 0)")
        return {}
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
    print(f"{cem_res.summary()} ({time.perf_counter() - t1:.0f} s)")
    return {e_main: cem_res.policy}


def run_sb3(df: pd.DataFrame, seeds: list[int], args: argparse.Namespace) -> str:
    """Train and evaluate the SB3 agent on the headline cell (skipped without nhms[rl])."""
    if args.sb3_steps == 0:
        return "SB3 skipped (--sb3-steps 0)"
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


def _mcnemar_by_energy(head: pd.DataFrame, summ_head: pd.DataFrame) -> list[str]:
    """Per energy: the most accurate policy against every other there and against passive."""
    out = []
    passive = head[head["policy"] == "passive"]
    for e in sorted(b for b in summ_head["budget"].unique() if b > 0):
        at = summ_head[summ_head["budget"] == e]
        if len(at) < 2 and passive.empty:
            continue
        best = at.sort_values("accuracy", kind="stable").iloc[-1]["policy"]
        sub = pd.concat([head[head["budget"] == e], passive])
        if len(at) == 1:  # a policy at its own energy (SB3): against all, on the same seeds
            sub = head
        out += [f"### McNemar (exact), {best} vs the others at E = {e:g}", ""]
        out += [md(mcnemar_table(sub, best)), ""]
    return out


def _grid_pairs(df: pd.DataFrame, e_main: float, ref: str = "pulsed") -> list[str]:
    """Per grid cell and magnitude scale: episodes, ``ref``'s accuracy with its interval, and
    its exact McNemar test against each other policy run on the same episodes."""
    at = df[df["budget"] == e_main]
    if ref not in set(at["policy"]):
        return []
    rows = []
    for key, g in at.groupby(["mismatch", "onset", "scale"], sort=False):
        a = g[g["policy"] == ref]
        if a.empty:
            continue
        n, k = len(a), int(a["correct"].sum())
        lo, hi = clopper_pearson(k, n)
        row: dict[str, Any] = dict(zip(["mismatch", "onset", "scale"], key, strict=True))
        row |= {"episodes": n, f"{ref}": k / n, "ci_low": lo, "ci_high": hi}
        for t in mcnemar_table(g, ref).itertuples(index=False):
            row[f"vs {t.policy}"] = f"{t[1]}/{t[2]} p={t.p:.2g}"
        rows.append(row)
    head = f"### {ref} per cell (E = {e_main:g}): accuracy, and McNemar's discordant pairs"
    return [head, "", md(pd.DataFrame(rows).fillna("-")), ""]


def _confusion(g: pd.DataFrame) -> str:
    conf = pd.crosstab(g["truth"], g["decision"]).reindex(
        index=list(HYPOTHESES), columns=list(HYPOTHESES), fill_value=0
    )
    return md(conf.rename(columns=lambda c: c[:8]).reset_index(names="truth"))


def write_report(
    df: pd.DataFrame, summ: pd.DataFrame, args: argparse.Namespace, wall: float, sb3: str
) -> None:
    e_main = args.main_energy
    out = [f"wall {wall:.0f} s; {len(df)} episodes; {sb3}", ""]
    in_head = (df["mismatch"] == HEAD[0]) & (df["onset"] == HEAD[1]) & (df["scale"] == 1.0)
    head = df[in_head]
    cols = ["policy", "budget", "energy", "accuracy", "ci_low", "ci_high", "ece", "log_score"]
    cols += ["isolations", "false_isolations", "delay_median_ms", "delay_p90_ms"]
    s = summ[(summ["mismatch"] == HEAD[0]) & (summ["onset"] == HEAD[1]) & (summ["scale"] == 1.0)]
    out += ["## Headline cell: full mismatch, random onset", "", md(s[cols]), ""]
    out += _mcnemar_by_energy(head, s)
    main_e = head[head["budget"].isin([0.0, e_main]) | (head["policy"] == "sb3-ppo")]
    for name, g in main_e.groupby("policy", sort=False):
        t, ece = reliability(g)
        out += [f"### Reliability, {name} at E = {g['budget'].iloc[0]:g} (ECE {ece:.3f})", ""]
        out += [md(t.reset_index(names="confidence bin")), ""]
    for key, g in head.groupby(["budget", "policy"], sort=True):
        budget, pol_name = float(key[0]), str(key[1])  # type: ignore[arg-type]
        out += [f"### Confusion, {pol_name} at E = {budget:g} (rows truth, columns decision)", ""]
        out += [_confusion(g), ""]
    grid = summ[(summ["scale"] == 1.0) & (summ["budget"] == e_main)]
    piv = grid.pivot_table(index=["mismatch", "onset"], columns="policy", values="accuracy")
    out += [f"## Mismatch x onset grid, accuracy at E = {e_main:g}", "", md(piv.reset_index())]
    out += ["", *_grid_pairs(df, e_main)]
    curve = s.pivot_table(index="budget", columns="policy", values="accuracy")
    out += ["", "## Accuracy vs energy (headline cell)", "", md(curve.reset_index()), ""]
    small = summ[(summ["mismatch"] == HEAD[0]) & (summ["onset"] == HEAD[1])]
    small = small[small["budget"] == e_main].pivot_table(
        index="scale", columns="policy", values="accuracy"
    )
    out += [f"## Fault magnitude scale (headline cell, E = {e_main:g})", ""]
    out += [md(small.reset_index()), ""]
    text = "\n".join(out)
    (args.out / "results.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
