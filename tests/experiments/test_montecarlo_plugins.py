"""Any detector the registry can build runs through the Monte Carlo benchmark."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import detectors
from nhms_env.experiments.montecarlo import (
    BenchmarkConfig,
    DetectorSpec,
    benchmark_detectors,
    detector_spec,
    parse_detectors,
    run_benchmark,
)
from nhms_env.experiments.montecarlo._chunk import simulate_residuals
from nhms_env.experiments.montecarlo._passes import RunStreams
from nhms_env.experiments.montecarlo._resolve import resolve_all

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner, Snapshot
    from tests.experiments.conftest import ShellLine

HERE = Path(__file__).parent
README = HERE.parents[1] / "README.md"


def _readme_example() -> tuple[str, str]:
    """The third-party detector and the command of README's benchmark section."""
    text = README.read_text()
    section = text.split("## Your own detector in the benchmark", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    cmd = re.search(r"```bash\n(.*?)```", section, re.S)
    assert code and cmd, "README's benchmark section lost its example"
    return code.group(1), cmd.group(1).strip()


def test_readme_example_is_short_and_complete() -> None:
    code, cmd = _readme_example()
    assert len(code.strip().splitlines()) <= 15
    assert "class Shewhart(Detector)" in code and "shewhart:Shewhart" in cmd


def test_readme_detector_end_to_end(
    nhms: NhmsRunner,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    snapshot: Snapshot,
    shell_line: ShellLine,
) -> None:
    """Exactly README's detector and command, through the real ``nhms`` entry point."""
    code, cmd = _readme_example()
    (tmp_path / "shewhart.py").write_text(code)
    words = shell_line(cmd)
    assert words[:2] == ["nhms", "benchmark"]
    before = snapshot(tmp_path)
    run = nhms(*words[1:], cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    out = tmp_path / words[words.index("--out") + 1]
    after = snapshot(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith(out.name + "/")} == before
    summary = pd.read_csv(out / "summary.csv").set_index(["scenario", "detector"])
    row = cast(pd.Series, summary.loc[("leak_step_0.2", "shewhart:Shewhart")])
    runs = int(words[words.index("--runs") + 1])
    assert row["threshold"] == 3.0 and row["runs"] == runs
    roc = pd.read_csv(out / "roc.csv")
    mine = roc[(roc.detector == "shewhart:Shewhart") & (roc.scenario == "fault_free")]
    thr = mine["threshold"].to_numpy()
    assert len(thr) == 41 and np.isclose(thr[0], 0.3) and np.isclose(thr[-1], 30.0)
    p_fa = mine["p_false_alarm"].to_numpy()
    # |z| > 0.3 somewhere in 8800 samples is certain, |z| > 30 impossible for this residual.
    assert p_fa[0] == 1.0 and p_fa[-1] == 0.0 and np.all(np.diff(p_fa) <= 0)
    # An independent check of the per-run false alarms: the standardised residual of the
    # fault-free runs against h = 3, computed here without the chunk runner.
    monkeypatch.syspath_prepend(str(tmp_path))
    from shewhart import Shewhart

    cfg = BenchmarkConfig.from_names(runs=runs, scenarios="leak_step_0.2", detectors="cusum")
    res = simulate_residuals(cfg, 0, 0, runs)
    expected = []
    for x in res:
        z = (x[10000:] - x[1000:10000].mean()) / x[1000:10000].std(ddof=1)
        stat = Shewhart(3.0).run(z).statistic
        expected.append(bool(stat[1200:].max() > 3.0))
    table = pd.read_csv(out / "runs.csv")
    got = table[(table.detector == "shewhart:Shewhart") & (table.scenario == "fault_free")]
    assert got["false_alarm"].tolist() == expected


@pytest.fixture
def plugins(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.syspath_prepend(str(HERE))
    import mc_plugins

    return mc_plugins


SMALL: dict[str, Any] = dict(runs=3, chunk_size=3, scenarios="fault_free,leak_step_0.2")


def test_per_threshold_passes_equal_one_crossing_pass(plugins) -> None:
    """Without threshold_crossing the detector runs once per threshold, with the same scores."""
    cfg = BenchmarkConfig.from_names(
        detectors="mc_plugins:Shewhart@2.2,mc_plugins:ShewhartPerThreshold@2.2", **SMALL
    )
    res = run_benchmark(cfg, workers=1, progress=False)
    for name in ("runs", "roc", "summary"):
        t = res.to_frame(name)
        a = t[t.detector == "mc_plugins:Shewhart@2.2"].drop(columns="detector")
        b = t[t.detector == "mc_plugins:ShewhartPerThreshold@2.2"].drop(columns="detector")
        pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))
    s = res.summary_table.set_index(["scenario", "detector"])
    # the level alarm's reversion is measured for both
    assert np.isfinite(
        cast(float, s.loc[("leak_step_0.2", "mc_plugins:Shewhart@2.2"), "mean_reversion_s"])
    )


def test_duck_typed_detector(plugins) -> None:
    cfg = BenchmarkConfig.from_names(
        detectors="mc_plugins:DuckShewhart,mc_plugins:Shewhart", **SMALL
    )
    t = run_benchmark(cfg, workers=1, progress=False).to_frame("roc")
    a = t[t.detector == "mc_plugins:DuckShewhart"].drop(columns="detector")
    b = t[t.detector == "mc_plugins:Shewhart"].drop(columns="detector")
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))


def test_in_control_estimates_reach_the_detector(plugins) -> None:
    """mu0/sigma parameters get the training estimates; others see the standardised input."""
    rng = np.random.default_rng(5)
    x = 3.0 + 2.0 * rng.standard_normal(500)
    with_params = detector_spec("mc_plugins:WithInControl")
    standardised = detector_spec("mc_plugins:Shewhart")
    resolved = resolve_all((with_params, standardised))
    streams = RunStreams(x, 3.0, 2.0, resolved)
    plugins.WithInControl.seen.clear()
    streams.statistic(with_params)
    mu0, sigma, seen = plugins.WithInControl.seen[-1]
    assert (mu0, sigma) == (3.0, 2.0) and np.array_equal(seen, x)
    np.testing.assert_array_equal(streams.statistic(standardised), np.abs((x - 3.0) / 2.0))


def test_registered_name_and_class_object(plugins) -> None:
    detectors.register_detector("test_shewhart", plugins.Shewhart)
    try:
        by_name = parse_detectors("test_shewhart@2.2")[0]
    finally:
        detectors.unregister_detector("test_shewhart")
    by_class = detector_spec(plugins.Shewhart, nominal=2.2, name="test_shewhart@2.2")
    assert by_name.grid == by_class.grid
    cfg = BenchmarkConfig.from_names(**SMALL)
    a = run_benchmark(replace(cfg, detectors=(by_class,)), workers=1, progress=False)
    assert set(a.summary_table["detector"]) == {"test_shewhart@2.2"}


def test_benchmark_glrts_are_the_paper_detectors() -> None:
    """adaptive_glrt (hysteresis on Eq. 41 of fixed_threshold_glrt's statistic) equals
    AdaptiveGLRT."""
    cfg = BenchmarkConfig.from_names(runs=1, scenarios="leak_step_0.2")
    x = simulate_residuals(cfg, 1, 0, 1)[0][10000:]
    fixed, adaptive = benchmark_detectors()[:2]
    streams = RunStreams(x, 0.0, 1.0, resolve_all((fixed, adaptive)))
    ref = detectors.AdaptiveGLRT(50, 90, 30, 30, 15, window=1201)
    res, glrt = ref.run_with_glrt(x)
    np.testing.assert_array_equal(streams.statistic(fixed), glrt)
    np.testing.assert_array_equal(streams.level(fixed, 100.0), glrt > 100.0)
    np.testing.assert_array_equal(streams.statistic(adaptive), res.statistic)
    np.testing.assert_array_equal(streams.level(adaptive, 30.0), res.alarm)
    # threshold_free holds: the statistic at threshold inf is the one at the nominal threshold
    inf_fixed = detectors.WindowedGLRT(1201, threshold=np.inf).run(x).statistic
    np.testing.assert_array_equal(inf_fixed, glrt)
    # one windowed-GLRT pass serves both detectors
    assert len(streams._stat) == 2


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ("nope", "unknown detector 'nope'"),
        ("cusum,cusum", "listed twice"),
        ("cusum,", "empty name"),
        ("cusum@abc", "must be a number"),
        ("cusum@inf", "finite"),
        ("windowed_glrt", "windowed_glrt@VALUE"),
        ("mc_plugins:NoThreshold", "threshold_param"),
        ("mc_plugins:Missing", "has no 'Missing'"),
    ],
)
def test_bad_detector_lists(plugins, text: str, msg: str) -> None:
    with pytest.raises(ValueError, match=re.escape(msg)):
        parse_detectors(text)


def test_the_benchmark_names_its_detectors_as_the_registry_does() -> None:
    """One vocabulary: every built-in spec's name is a registry name, and the former names
    are aliases that give the same spec under the registry's name (a threshold kept)."""
    from nhms_env.experiments.montecarlo import DETECTOR_ALIASES

    names = [s.name for s in benchmark_detectors()]
    assert names[:2] == ["fixed_threshold_glrt", "adaptive_glrt"]
    assert set(names) <= set(detectors.detector_names())
    assert set(DETECTOR_ALIASES.values()) <= set(names)
    old = parse_detectors("glrt_fixed,glrt_adaptive@20")
    new = parse_detectors("fixed_threshold_glrt,adaptive_glrt@20")

    def key(specs: tuple[DetectorSpec, ...]) -> list[tuple[Any, ...]]:
        return [(s.name, s.detector, s.nominal, s.grid, s.params, s.in_control) for s in specs]

    assert key(old) == key(new)
    assert [s.name for s in old] == ["fixed_threshold_glrt", "adaptive_glrt@20"]
    assert old[1].input is not None and old[1].input.name == "fixed_threshold_glrt"
    with pytest.raises(ValueError, match="listed twice"):
        BenchmarkConfig.from_names(detectors="glrt_fixed,fixed_threshold_glrt")


def test_parse_sets_nominal_and_keeps_builtin_grid() -> None:
    (spec,) = parse_detectors("cusum@10")
    builtin = benchmark_detectors()[2]
    assert spec.name == "cusum@10" and spec.nominal == 10.0
    assert set(builtin.grid) < set(spec.grid) and 10.0 in spec.grid
    assert spec.grid[spec.nominal_index] == 10.0


def test_spec_checks() -> None:
    with pytest.raises(ValueError, match="in_control"):
        DetectorSpec("x", "cusum", 1.0, (1.0,), in_control="magic")
    with pytest.raises(ValueError, match="grid value"):
        DetectorSpec("x", "cusum", 1.0, (1.0, float("nan")))
    with pytest.raises(ValueError, match="nominal"):
        DetectorSpec("x", "cusum", cast(Any, "1"), (1.0,))


@given(
    stat=hnp.arrays(np.float64, st.integers(0, 60), elements=st.floats(-5, 5, width=32)),
    grid=st.lists(st.floats(-6, 6, width=32), min_size=1, max_size=8, unique=True),
    start=st.integers(0, 70),
)
def test_first_crossings_is_the_first_sample_above_each_threshold(stat, grid, start) -> None:
    from nhms_env.experiments.montecarlo._passes import first_crossings

    g = np.sort(np.asarray(grid))
    got = first_crossings(stat, g, start)
    for k, c in enumerate(g):
        above = np.flatnonzero(stat[start:] > c)
        assert got[k] == (above[0] if above.size else -1)


def test_entry_point_detector(plugins, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A detector an installed distribution publishes in the group nhms.detectors."""
    dist = tmp_path / "shewhart_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: shewhart-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[nhms.detectors]\nep_shewhart = mc_plugins:Shewhart\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = BenchmarkConfig.from_names(detectors="ep_shewhart@2.2,mc_plugins:Shewhart@2.2", **SMALL)
    t = run_benchmark(cfg, workers=1, progress=False).to_frame("roc")
    a = t[t.detector == "ep_shewhart@2.2"].drop(columns="detector")
    b = t[t.detector == "mc_plugins:Shewhart@2.2"].drop(columns="detector")
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))
