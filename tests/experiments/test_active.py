"""Issue 18 part 5: ``nhms active``, policies compared at equal energy on paired episodes.

An episode of the active env costs about 1000 isolator steps, so the runs here are small
(one episode per class: 7 per policy) and shared through module fixtures.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pytest

from nhms_env.envs import (
    HYPOTHESES,
    PassivePolicy,
    make_policy,
    policy_names,
    register_policy,
    resolve_policy,
    unregister_policy,
)
from nhms_env.experiments.active import POLICY_COLUMNS, ActiveConfig, run_active

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner, Snapshot
    from tests.experiments.conftest import ShellLine

HERE = Path(__file__).parent
README = HERE.parents[1] / "README.md"
E = 0.006
SMALL: dict[str, Any] = {"energy": E, "episodes_per_class": 1, "chunk_size": 4}


@pytest.fixture
def plugins(monkeypatch: pytest.MonkeyPatch):
    """tests/experiments on sys.path here and on PYTHONPATH for subprocesses and workers."""
    monkeypatch.syspath_prepend(str(HERE))
    path = os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH", "")) if p)
    monkeypatch.setenv("PYTHONPATH", path)
    import active_plugins

    return active_plugins


@pytest.fixture(scope="module")
def local():
    import sys

    sys.path.insert(0, str(HERE))
    try:
        cfg = ActiveConfig(["passive", "prbs", "active_plugins:Greedy"], **SMALL)
        return run_active(cfg, workers=1, progress=False)
    finally:
        sys.path.remove(str(HERE))


# --- the registry ---------------------------------------------------------------------------


def test_registry_resolves_every_kind_of_spec(plugins, tmp_path: Path, monkeypatch) -> None:
    assert {"passive", "random", "sinusoid", "prbs", "pulsed", "designed", "adaptive"} <= set(
        policy_names()
    )
    assert isinstance(make_policy("passive", energy=E), PassivePolicy)
    assert isinstance(make_policy("active_plugins:Constant", energy=E), plugins.Constant)
    register_policy("mine", plugins.Constant)
    try:
        assert make_policy("mine", energy=0.02).a == pytest.approx(0.2)
        with pytest.raises(ValueError, match="registered already"):
            register_policy("mine", plugins.Constant)
    finally:
        unregister_policy("mine")
    dist = tmp_path / "pol_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: pol-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[nhms.policies]\nep_const = active_plugins:Constant\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "ep_const" in policy_names()
    assert resolve_policy("ep_const") is plugins.Constant


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("nope", "unknown policy 'nope'; known: adaptive, designed, passive"),
        ("Passive", "unknown policy 'Passive'"),  # names match exactly
        ("no_such_module:X", "cannot import module 'no_such_module'"),
        ("active_plugins:Missing", "has no 'Missing'"),
        ("active_plugins:NoEnergy", "could not be built with energy=0.006"),
        ("sb3:missing.zip", "give an existing saved SB3 model"),
        ("", "non-empty"),
    ],
)
def test_bad_specs_are_one_clear_error(plugins, spec: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_policy(spec, energy=E)


def test_bad_config() -> None:
    cases: list[tuple[dict[str, Any], str]] = [
        ({"policies": ["prbs", "prbs"]}, "once"),
        ({"policies": "prbs"}, "sequence"),
        ({"energy": -1.0}, "energy"),
        ({"energy": 0.0}, "energy must be a finite number > 0"),
        ({"onset": (0.0, 1.0)}, "onset must end before the episode does"),
        ({"episodes_per_class": 0}, "episodes_per_class"),
        ({"onset": (0.5, 0.1)}, "onset"),
        ({"magnitude_scale": 0.0}, "magnitude_scale"),
        ({"magnitude_scale": 100.0}, "magnitude_scale 100"),
        ({"plant_uncertainty": "nope=0.1"}, "nope"),
        ({"seed": -1}, "seed"),
    ]
    for kw, match in cases:
        args: dict[str, Any] = {"policies": ["prbs"], "energy": E, **kw}
        with pytest.raises(ValueError, match=match):
            ActiveConfig(**args)


def test_magnitude_scale_scales_additive_ranges_and_deviations_from_one() -> None:
    from nhms_env.envs import DEFAULT_MAGNITUDES

    sampler = ActiveConfig(["prbs"], E, magnitude_scale=0.5).fault_sampler()
    m = getattr(sampler, "ranges", sampler.magnitudes)  # FaultSampler(magnitude_scale=): ranges
    lo, hi = DEFAULT_MAGNITUDES["leakage"]
    assert m["leakage"] == pytest.approx((0.5 * lo, 0.5 * hi))
    lo, hi = DEFAULT_MAGNITUDES["friction"]
    assert m["friction"] == pytest.approx((1 + 0.5 * (lo - 1), 1 + 0.5 * (hi - 1)))


def test_factories_taking_latest_onset_get_the_end_of_the_onset_range() -> None:
    from nhms_env.experiments.active._chunk import build

    seen: list[float | None] = []

    def waits(energy: float, latest_onset: float = -1.0) -> PassivePolicy:
        seen.append(latest_onset)
        return PassivePolicy()

    def plain(energy: float) -> PassivePolicy:
        seen.append(None)
        return PassivePolicy()

    cfg = ActiveConfig(["adaptive", "pulsed"], E, onset=(0.1, 0.8))
    build(cfg, 0, waits)
    build(cfg, 1, plain)
    assert seen == [0.8, None]
    assert build(cfg, 0, None).latest_onset == 0.8  # the built-in adaptive waits for it


# --- the run and its tables -----------------------------------------------------------------


def test_policies_see_the_same_stratified_episodes_within_budget(local) -> None:
    ep = local.episodes
    seeds = {p: tuple(g["seed"]) for p, g in ep.groupby("policy")}
    assert len(set(seeds.values())) == 1  # paired
    truth = ep.groupby("policy")["truth"].apply(lambda s: sorted(s))
    assert all(t == sorted(HYPOTHESES) for t in truth)  # one episode of each class
    assert (ep["energy"] <= E * (1 + 1e-9)).all()
    greedy = ep[ep["policy"] == "active_plugins:Greedy"]["energy"]
    np.testing.assert_allclose(greedy, E, rtol=1e-9)  # capped at the budget, not 1 per step
    onset = ep[ep["truth"] != "no_fault"]["onset_step"]
    assert ((onset >= 0) & (onset <= 500)).all()  # U(0, 0.5) s


def test_policies_table_follows_the_episodes(local) -> None:
    from scipy.stats import binomtest

    t = local.policies.set_index("policy")
    assert list(local.policies.columns) == list(POLICY_COLUMNS)
    for name, g in local.episodes.groupby("policy"):
        row = t.loc[name]
        k, n = int(g["correct"].sum()), len(g)
        ci = binomtest(k, n).proportion_ci(0.95, method="exact")
        assert row["accuracy"] == k / n and row["episodes"] == n == 7
        assert row["accuracy_low"] == pytest.approx(ci.low)
        assert row["accuracy_high"] == pytest.approx(ci.high)
        assert row["energy_max"] == g["energy"].max()
    assert t.loc["passive", "energy"] == 0.0


def test_mcnemar_confusion_and_reliability_are_consistent(local) -> None:
    ep = local.episodes.set_index(["policy", "seed"])["correct"]
    for r in local.mcnemar.itertuples(index=False):
        a, b = ep[r.policy_a], ep[r.policy_b]
        assert r.only_a_right == int((a & ~b).sum()) and r.only_b_right == int((~a & b).sum())
        assert r.both_right + r.only_a_right + r.only_b_right + r.both_wrong == r.episodes
        assert 0.0 <= r.p_value <= 1.0
    assert len(local.mcnemar) == 3
    conf = local.confusion
    assert (conf.groupby("policy")["episodes"].sum() == 7).all()
    diag = conf[conf["truth"] == conf["decision"]].groupby("policy")["episodes"].sum()
    acc = local.policies.set_index("policy")["accuracy"]
    assert (diag / 7 == acc.reindex(diag.index)).all()
    assert (local.reliability.groupby("policy")["n"].sum() == 7).all()


@pytest.mark.slow
def test_chunking_and_worker_processes_do_not_change_results(local, plugins) -> None:
    cfg = ActiveConfig(["active_plugins:Greedy"], energy=E, episodes_per_class=1, chunk_size=3)
    res = run_active(cfg, workers=2, progress=False)
    mine = local.episodes[local.episodes["policy"] == "active_plugins:Greedy"]
    pd.testing.assert_frame_equal(res.episodes, mine.reset_index(drop=True))


@pytest.mark.slow
def test_dask_scheduler_gives_the_local_results(local, plugins) -> None:
    import distributed

    cfg = ActiveConfig(["passive", "prbs", "active_plugins:Greedy"], **SMALL)
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        scheduler_kwargs={"host": "127.0.0.1"},
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        res = run_active(cfg, scheduler=cluster.scheduler_address, progress=False)
    for name in ("episodes", "policies", "mcnemar", "confusion", "reliability"):
        pd.testing.assert_frame_equal(res.to_frame(name), local.to_frame(name))


def test_resume_from_a_checkpoint_by_the_benchmark_rules(local, plugins, tmp_path: Path) -> None:
    from nhms_env.experiments.active import _checkpoint
    from nhms_env.experiments.active._chunk import run_chunk
    from nhms_env.experiments.active._config import tasks

    cfg = ActiveConfig(["passive", "prbs", "active_plugins:Greedy"], **SMALL)
    out = tmp_path / "a"
    ckpt = _checkpoint.checkpoint_path(out)
    assert ckpt == tmp_path / "a.checkpoint"
    seeds = cfg.episode_seeds()
    all_tasks = tasks(cfg, len(seeds))
    # the chunks of a run whose workers were lost after two tasks
    first = [run_chunk((cfg, j, lo, hi, None, seeds[lo:hi])) for j, lo, hi in all_tasks[:2]]
    _checkpoint.save(ckpt, cfg, first, len(all_tasks))
    with pytest.raises(ValueError, match="add --resume"):
        run_active(cfg, out=out, workers=1, progress=False)
    other = ActiveConfig(["passive", "prbs", "active_plugins:Greedy"], **(SMALL | {"seed": 1}))
    with pytest.raises(ValueError, match="another comparison"):
        run_active(other, out=out, workers=1, progress=False, resume=True)
    assert not out.exists()
    # the final write fails (a directory nhms did not write took --out while the missing
    # chunks ran): the finished chunks are kept whole for a second --resume
    from nhms_env.experiments.active import _result

    write = _result.ActiveResult.write

    def write_then_lose_out(self, tmp):
        write(self, tmp)
        out.mkdir()
        (out / "mine.txt").write_text("a user's file")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_result.ActiveResult, "write", write_then_lose_out)
        with pytest.raises(ValueError, match=r"nhms did not write|already holds|not empty"):
            run_active(cfg, out=out, workers=1, progress=False, resume=True)
    assert (out / "mine.txt").read_text() == "a user's file"
    assert len(_checkpoint.load(ckpt, cfg, set(all_tasks))) == 2
    (out / "mine.txt").unlink()
    out.rmdir()
    res = run_active(cfg, out=out, workers=1, progress=False, resume=True)
    pd.testing.assert_frame_equal(res.episodes, local.episodes)
    assert not ckpt.exists() and (out / "policies.csv").is_file()


# --- the command line -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("policy", "match"),
    [
        ("nope", r"unknown policy 'nope'"),
        ("active_plugins:NaNPolicy", r"returned array\(\[ 0., nan\]\) at step 3"),
        ("active_plugins:WrongShape", r"two finite numbers \(valve, supply\), shape \(2,\)"),
        ("active_plugins:Raises", r"raised RuntimeError in act at step 0 .*my policy broke"),
    ],
)
def test_bad_policy_is_one_line_exit_2_nothing_written(
    nhms: NhmsRunner, plugins, tmp_path: Path, snapshot: Snapshot, policy: str, match: str
) -> None:
    before = snapshot(tmp_path)
    out = tmp_path / "a"
    run = nhms(
        "active", "--out", str(out), "--policies", f"{policy},passive", "--energy", "0.006",
        "--episodes-per-class", "1", "--workers", "1", "--quiet", cwd=tmp_path,
    )  # fmt: skip
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr
    assert lines[0].startswith("nhms active: error: ") and re.search(match, lines[0]), lines[0]
    assert snapshot(tmp_path) == before and not out.exists()
    assert not (tmp_path / "a.checkpoint").exists()


@pytest.mark.parametrize("energy", ["0", "-1", "nan"])
def test_energy_must_be_positive_named_as_the_flag(
    nhms: NhmsRunner, tmp_path: Path, snapshot: Snapshot, energy: str
) -> None:
    before = snapshot(tmp_path)
    run = nhms(
        "active", "--out", str(tmp_path / "a"), "--policies", "passive", "--energy", energy,
        "--episodes-per-class", "1", "--workers", "1", "--quiet", cwd=tmp_path,
    )  # fmt: skip
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr
    assert "argument --energy" in lines[0] and "positive" in lines[0], lines[0]
    assert snapshot(tmp_path) == before


def _readme_example() -> tuple[str, str]:
    text = README.read_text()
    section = text.split("## Your own policy in `nhms active`", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    cmd = re.search(r"```bash\n(.*?)```", section, re.S)
    assert code and cmd, "README's nhms active section lost its example"
    return code.group(1), cmd.group(1).strip()


def test_readme_policy_end_to_end(
    nhms: NhmsRunner, tmp_path: Path, snapshot: Snapshot, shell_line: ShellLine
) -> None:
    """README's policy and command through the real ``nhms`` entry point (1 episode per
    class instead of README's 30, one worker)."""
    code, cmd = _readme_example()
    assert len(code.strip().splitlines()) <= 15
    (tmp_path / "chirp.py").write_text(code)
    words = shell_line(cmd)
    assert words[:2] == ["nhms", "active"]
    words[words.index("--episodes-per-class") + 1] = "1"
    before = snapshot(tmp_path)
    run = nhms(*words[1:], "--workers", "1", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    assert "active: 100%" in run.stderr and "21/21" in run.stderr  # the progress bar
    out = tmp_path / words[words.index("--out") + 1]
    after = snapshot(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith(out.name + "/")} == before
    t = pd.read_csv(out / "policies.csv")
    assert list(t["policy"]) == ["pulsed", "random", "chirp:Chirp"]
    assert set(POLICY_COLUMNS) <= set(t.columns) and (t["episodes"] == 7).all()
    assert (t["energy_max"] <= 0.006 * (1 + 1e-9)).all()
    # the chirp's energy is its own (about E), not a copy of the budget
    assert 0.004 < float(t.loc[t.policy == "chirp:Chirp", "energy"].iloc[0]) <= 0.006 * 1.000001
    pd.testing.assert_frame_equal(pd.read_parquet(out / "policies.parquet"), t)
    for name in ("episodes", "mcnemar", "confusion", "reliability"):
        assert (out / f"{name}.csv").is_file() and (out / f"{name}.parquet").is_file()
    for fig in ("accuracy.png", "confusion.png", "reliability.png"):
        assert (out / fig).stat().st_size > 1000
    readme = (out / "README.md").read_text()
    assert "chirp:Chirp" in readme and "McNemar" in readme
    assert "chirp:Chirp" in run.stdout
