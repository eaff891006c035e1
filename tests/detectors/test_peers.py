"""The field's detectors (detectors.peers): protocol, agreement with the packages they wrap,
calibration like ours, and one line naming the extra when a package is absent."""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from detectors import (
    calibrate_arl,
    check_detector,
    detector_names,
    make_detector,
    measure_arl0,
)
from detectors.peers import FOCuS, RiverADWIN, RiverPageHinkley

#: the tests of what the adapters compute need the extra; those of its absence do not
needs_peers = pytest.mark.skipif(
    not all(importlib.util.find_spec(m) for m in ("river", "changepoint_online")),
    reason='the optional extra is not installed (pip install "nhms[peers]")',
)

PEERS = ("river_page_hinkley", "river_adwin", "focus")
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", PEERS)
@needs_peers
def test_registered_and_conforming(name: str) -> None:
    assert name in detector_names()
    det = make_detector(name)
    check_detector(det, n_samples=600, seed=3).raise_if_failed()
    assert det.threshold_crossing and det.restarts


def _drift():
    from river import drift

    return drift


def _river_alarms(make, x: np.ndarray) -> list[int]:

    det, out = make(), []
    for i, v in enumerate(x.tolist()):
        det.update(v)
        if det.drift_detected:
            out.append(i)
    return out


@needs_peers
@pytest.mark.parametrize("threshold", [5.0, 20.0, 50.0])
@pytest.mark.parametrize("mode", ["both", "up", "down"])
def test_page_hinkley_alarms_are_rivers(threshold: float, mode: str) -> None:
    # every alarm, restarts included (River resets itself after a drift, as the adapter does)
    rng = np.random.default_rng(7)
    x = rng.standard_normal(9000) + np.repeat([0.0, 0.8, -0.8], 3000)
    ours = RiverPageHinkley(threshold=threshold, mode=mode).run(x)
    theirs = _river_alarms(lambda: _drift().PageHinkley(threshold=threshold, mode=mode), x)
    assert list(ours.alarms) == theirs
    assert len(theirs) >= 1


@needs_peers
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    threshold=st.floats(0.5, 60.0),
    delta=st.sampled_from([0.0, 0.005, 0.3]),
    min_instances=st.integers(1, 60),
    alpha=st.sampled_from([1.0, 1.0 - 1e-4, 0.95]),
    mode=st.sampled_from(["both", "up", "down"]),
    shift=st.floats(-3.0, 3.0),
)
def test_page_hinkley_statistic_is_rivers_bit_for_bit(
    seed: int,
    threshold: float,
    delta: float,
    min_instances: int,
    alpha: float,
    mode: str,
    shift: float,
) -> None:
    # the compiled recursion against River's own update, restarts included; in chunks and
    # sample by sample (update) alike
    x = np.random.default_rng(seed).standard_normal(1500) + np.repeat([0.0, shift, 0.0], 500)
    kw: dict[str, Any] = {"threshold": threshold, "delta": delta, "alpha": alpha}
    kw |= {"min_instances": min_instances, "mode": mode}
    ref, stat, alarms = _drift().PageHinkley(**kw), [], []
    for v in x.tolist():
        ref.update(v)
        up = ref._sum_increase - ref._min_increase
        down = ref._max_decrease - ref._sum_decrease
        s = {"up": up, "down": down}.get(mode, max(up, down))
        stat.append(s if ref._x_mean.n >= min_instances else 0.0)
        alarms.append(ref.drift_detected)
    det = RiverPageHinkley(**kw)
    batch = det.run(x)
    np.testing.assert_array_equal(batch.statistic, stat)
    assert list(batch.alarms) == [i for i, a in enumerate(alarms) if a]
    det.reset()
    assert [det.update(v) for v in x[:300].tolist()] == stat[:300]


@needs_peers
@pytest.mark.parametrize("h", [0.3, 1.1, 2.6, 4.0])
def test_adwin_first_alarm_is_rivers_at_the_grid_value_above(h: float) -> None:
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.standard_normal(4000), 0.6 + rng.standard_normal(4000)])
    ours = RiverADWIN(h=h).run(x)
    hj = (math.floor(h / 0.25) + 1) * 0.25
    theirs = _river_alarms(lambda: _drift().ADWIN(delta=math.exp(-hj)), x)
    assert theirs and ours.alarms[0] == theirs[0]
    # threshold-free statistic: the largest grid member alarmed so far, never decreasing
    free = RiverADWIN(h=math.inf).run(x).statistic
    assert np.all(np.diff(free) >= 0)
    assert np.all(np.isin(np.unique(free), np.arange(0, 101) * 0.25))
    assert int(np.argmax(free > h)) == ours.alarms[0]


@needs_peers
def test_focus_statistic_is_packages_and_the_exact_glr() -> None:
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.standard_normal(400), 0.5 + rng.standard_normal(200)])
    stat = FOCuS(threshold=math.inf).run(x).statistic
    from changepoint_online import Focus, Gaussian

    f, ref = Focus(Gaussian(loc=0.0)), []
    for v in x.tolist():
        f.update(v)
        ref.append(f.statistic())
    np.testing.assert_array_equal(stat, ref)
    # brute force: max over change times tau of S^2 / (2 (n - tau)), S the sum after tau
    for n in (1, 50, 399, 450, 600):
        tail = np.cumsum(x[:n][::-1])
        brute = float(np.max(tail**2 / (2.0 * np.arange(1, n + 1))))
        assert stat[n - 1] == pytest.approx(brute, rel=1e-9)


@needs_peers
@pytest.mark.slow
@pytest.mark.parametrize("name", ["river_page_hinkley", "focus"])
def test_calibrated_to_a_short_arl0_and_measured_independently(name: str) -> None:
    det = make_detector(name)
    cal = calibrate_arl(det, 300.0, seed=1, method="direct", n_runs=400)
    got = measure_arl0(cal.apply(det), seed=2, method="direct", n_runs=400, run_length=2400)
    # two independent estimates of the same ARL: their intervals overlap
    assert got.ci_low <= cal.arl0_high and cal.arl0_low <= got.ci_high, (cal, got)
    assert cal.arl0_low <= 300.0 <= cal.arl0_high


def _without(package: str, cmd: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """Run ``cmd`` with ``package`` made unimportable, as when the extra is not installed."""
    shadow = tmp_path / "shadow"
    (shadow / package).mkdir(parents=True)
    (shadow / package / "__init__.py").write_text(
        f"raise ModuleNotFoundError(\"No module named '{package}'\", name={package!r})\n"
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(shadow), str(ROOT), env.get("PYTHONPATH", "")])
    return subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)


@pytest.mark.parametrize(
    ("name", "package"),
    [("river_page_hinkley", "river"), ("river_adwin", "river"), ("focus", "changepoint_online")],
)
def test_absent_package_is_one_line_naming_the_extra(name: str, package: str, tmp_path: Path):
    code = (
        "import detectors\n"
        f"assert {name!r} in detectors.detector_names()\n"
        "try:\n"
        f"    detectors.make_detector({name!r})\n"
        "except ValueError as exc:\n"
        "    print(exc)\n"
    )
    out = _without(package, [sys.executable, "-c", code], tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1 and 'pip install "nhms[peers]"' in lines[0] and name in lines[0]


def test_absent_package_cli_is_one_line(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("nhms")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]
    cmd += ["benchmark", "--out", str(tmp_path / "b"), "--runs", "1", "--scenarios"]
    cmd += ["fault_free", "--detectors", "cusum,river_adwin", "--workers", "1", "--quiet"]
    out = _without("river", cmd, tmp_path)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert 'pip install "nhms[peers]"' in lines[0] and "river_adwin" in lines[0]
    assert not (tmp_path / "b").exists()


def test_importing_the_peers_module_imports_no_peer_package() -> None:
    code = "import sys, detectors.peers, detectors.registry\n"
    code += "print(any(m in sys.modules for m in ('river', 'changepoint_online')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
