"""``import detectors``, ``import validation`` and ``import nhms_env`` load no heavy library.

Facts about ``sys.modules`` in a fresh interpreter, not timings (those are in
benchmarks/imports.py); and the lazy names stay complete: every name of ``__all__`` resolves,
``dir()`` lists it, and the envs are registered with Gymnasium after ``import nhms_env``.
"""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

PACKAGES = ("detectors", "validation", "nhms_env", "nhms_env.experiments")
#: Loaded only when used (benchmarks/imports.py prints which ones an eager import loads).
HEAVY: tuple[str, ...] = ("gymnasium", "pandas", "scipy.stats", "statsmodels", "matplotlib")
HEAVY += ("numba", "distributed", "faultdiagnosistoolbox")


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.mark.parametrize("package", PACKAGES)
def test_import_loads_no_heavy_library(package: str) -> None:
    loaded = _run(
        f"import sys, {package}\n"
        f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))\n"
        # numba-compiled kernel modules are the package's own: none may be imported yet
        f"print(' '.join(m for m in sys.modules if 'kernel' in m))\n"
    ).split("\n")
    assert loaded[0] == "", f"import {package} loaded {loaded[0]}"
    assert loaded[1] == "", f"import {package} imported the kernel modules {loaded[1]}"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_and_is_listed(package: str) -> None:
    module = importlib.import_module(package)
    assert set(module.__all__) <= set(dir(module))
    for name in module.__all__:
        assert getattr(module, name) is not None, name
    with pytest.raises(AttributeError, match="no_such_name"):
        module.no_such_name  # noqa: B018


def test_envs_registered_once_gymnasium_is_imported() -> None:
    out = _run(
        "import sys, nhms_env\n"
        "assert 'gymnasium' not in sys.modules\n"
        "import gymnasium as gym\n"
        "env = gym.make('nhms_env/NHMS-v0')\n"
        "print(type(env.unwrapped).__name__, 'nhms_env/NHMSActiveDiagnosis-v0' in gym.registry)\n"
    )
    assert out.split() == ["NHMSEnv", "True"]


def test_envs_registered_when_gymnasium_came_first() -> None:
    out = _run(
        "import gymnasium as gym, nhms_env\n"
        "print(type(gym.make('nhms_env/NHMS-v0').unwrapped).__name__)\n"
    )
    assert out.split() == ["NHMSEnv"]


def test_kernels_salted_when_a_detector_module_is_imported_directly() -> None:
    # numba cache coherence must not depend on going through the package's namespace
    out = _run(
        "import sys\nfrom detectors.cusum import CUSUM\n"
        "print('detectors._kernels' in sys.modules)\n"
    )
    assert out.split() == ["True"]


def test_experiments_reproduce_is_the_function_whatever_the_import_order() -> None:
    """The submodule ``experiments.reproduce`` does not hide the function of that name."""
    out = _run(
        "import nhms_env.experiments.reproduce\n"
        "from nhms_env.experiments import reproduce\n"
        "import nhms_env.experiments as e\n"
        "print(callable(reproduce), type(reproduce).__name__, e.reproduce is reproduce)\n"
    )
    assert out.split() == ["True", "function", "True"]


#: Command lines refused before any data is read or simulated: the refusal needs none of
#: the heavy libraries, so a typo costs ~0.1 s, not the ~1 s of loading them (nhms_env/cli.py).
REFUSED_EARLY = [
    ["validate", "{rec}", "--out", "{dir}"],  # --out holds the input
    ["validate", "{rec}", "--out", "{dir}/o", "--columns", "p"],
    ["detect", "{rec}", "--out", "{dir}"],
    ["detect", "{rec}", "--out", "{dir}/o", "--calibrate", "2:1", "--arl0", "1"],
    ["detect", "{rec}", "--out", "{dir}/o", "--arl0", "1"],
    ["benchmark", "--out", "{dir}/o", "--arl0-samples", "1e6"],
    ["benchmark", "--out", "{dir}/o", "--plant-uncertainty", "cL=-1"],
    ["benchmark", "--out", "{dir}/o", "--plant-offset", "cL"],
    ["simulate", "--out", "{dir}"],  # not empty
]


@pytest.mark.parametrize(
    "argv", REFUSED_EARLY, ids=[" ".join(a[:1] + a[3:]) for a in REFUSED_EARLY]
)
def test_a_refused_command_line_loads_no_heavy_library(argv: list[str], tmp_path) -> None:
    rec = tmp_path / "rec.csv"
    rec.write_text("time,position,pressure,valve,supply\n")
    args = [a.format(rec=rec, dir=tmp_path) for a in argv]
    out = _run(
        "import sys\n"
        "from nhms_env.cli import main\n"
        f"status = main({args!r})\n"
        f"print(status, ' '.join(m for m in {HEAVY!r} if m in sys.modules) or '-')\n"
    )
    assert out.split("\n")[0] == "2 -", out


def test_detection_metrics_and_a_detector_run_load_no_scipy_stats() -> None:
    # what `nhms detect` computes on a recording: scipy.stats (~0.7 s to import) is needed
    # only for an ARL interval (detectors.arl_interval), which detect does not compute
    out = _run(
        "import sys\n"
        "import numpy as np\n"
        "from detectors import CUSUM, arl_interval, detection_metrics\n"
        "x = np.random.default_rng(0).standard_normal(500)\n"
        "res = CUSUM().run(x)\n"
        "fault = np.arange(500) >= 250\n"
        "detection_metrics(res.alarm, fault, dt=1e-3)\n"
        "print('scipy.stats' in sys.modules)\n"
        "arl_interval([10.0, 20.0, 30.0])\n"
        "print('scipy.stats' in sys.modules)\n"
    )
    assert out.split() == ["False", "True"]


@pytest.mark.parametrize("command", ["validate", "detect"])
def test_a_recording_refused_while_reading_loads_no_numba(command: str, tmp_path) -> None:
    # the reader needs pandas; the residual and the detectors (numba) come after the checks
    rec = tmp_path / "rec.csv"
    rec.write_text("time,position,pressure,valve,supply\n0,1,2,3,abc\n")
    args = [command, str(rec), "--out", str(tmp_path / "o")]
    out = _run(
        "import sys\n"
        "from nhms_env.cli import main\n"
        f"status = main({args!r})\n"
        "print(status, ' '.join(m for m in ('numba', 'scipy.stats', 'matplotlib')"
        " if m in sys.modules) or '-')\n"
    )
    assert out.split("\n")[0] == "2 -", out
