"""README's examples of the three uses, run as a reader would run them (the detector and the
policy sections have their own end-to-end tests in tests/experiments/)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(heading: str, lang: str = "python") -> str:
    """The first ``lang`` code block of README's section under ``heading``."""
    section = README.read_text().split(heading, 1)[1].split("\n## ", 1)[0]
    found = re.search(rf"```{lang}\n(.*?)```", section, re.S)
    assert found, f"README's section {heading!r} lost its {lang} example"
    return found.group(1)


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(cwd), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=900
    )


@pytest.mark.slow
def test_the_compare_detectors_script_runs(tmp_path: Path) -> None:
    """README's script, with 3 runs instead of 10 (the equal-ARL0 calibration, most of its
    cost, is the same)."""
    code = _block("## 1. Compare detectors")
    assert "runs=10" in code and "arl0_s=5.0" in code
    code = code.replace("runs=10", "runs=3")
    (tmp_path / "compare.py").write_text(code)
    run = _run(["compare.py"], tmp_path)
    assert run.returncode == 0, run.stderr
    assert "every detector calibrated to ARL0 = 5 s" in run.stdout, run.stdout
    for name in ("cusum", "glr_cusum_exact", "ewma"):
        assert re.search(rf"{name}: (h|L) = [\d.]+ .*measured ARL0", run.stdout), (name, run.stdout)


def _property_tests(tmp_path: Path, detector_code: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "shewhart.py").write_text(detector_code)
    (tmp_path / "test_shewhart.py").write_text(_block("## 3. Property-test your own detector"))
    return _run(["-m", "pytest", "-q", "-p", "no:cacheprovider", "test_shewhart.py"], tmp_path)


def test_the_property_tests_pass_on_the_readme_detector(tmp_path: Path) -> None:
    run = _property_tests(tmp_path, _block("### Your own detector in the benchmark"))
    assert run.returncode == 0, run.stdout + run.stderr
    passed = re.search(r"(\d+) passed", run.stdout)
    assert passed and int(passed.group(1)) >= 10, run.stdout  # every check, twice, + property


def test_the_property_tests_catch_a_detector_that_misses_jumps(tmp_path: Path) -> None:
    """The example's property can fail: a Shewhart chart whose limit is 100 sigma too high."""
    code = _block("### Your own detector in the benchmark")
    assert "np.abs(x) > self.h" in code
    run = _property_tests(tmp_path, code.replace("np.abs(x) > self.h", "np.abs(x) > self.h + 100"))
    assert run.returncode == 1, run.stdout + run.stderr
    assert "test_a_jump_of_20_sigma_alarms_at_once FAILED" in run.stdout or re.search(
        r"FAILED test_shewhart.py::test_a_jump_of_20_sigma_alarms_at_once", run.stdout
    ), run.stdout
