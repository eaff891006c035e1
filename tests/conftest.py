"""Test-suite configuration.

Hypothesis is derandomised by default (profile ``deterministic``): every run, local or CI,
draws the same examples, so the result depends on the code, not on which examples a fresh
clone happens to draw. Exploring new examples is opt-in: ``HYPOTHESIS_PROFILE=explore`` or
``pytest --hypothesis-profile=explore`` (failures are kept in .hypothesis/ and replayed).
"""

import os
from pathlib import Path

# numba at optimisation level 1 unless the caller chose one: a fresh clone compiles every
# kernel from an empty cache, and level 1 takes about a third less CPU to compile them (the
# active env, the simulator and the GLRT kernels: 73 s against 107 s) for the same results,
# bit for bit (LLVM's passes keep IEEE semantics without fast-math; the digest, regression
# and shipped-calibration tests compare with numbers computed at level 3). Its cache is the
# suite's own: numba's cache index does not record the level, so level-1 code in the tree's
# __pycache__ would be loaded by a later benchmark run. Subprocesses inherit both settings.
os.environ.setdefault("NUMBA_OPT", "1")
os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    str(
        Path(__file__).resolve().parent.parent
        / ".pytest_cache"
        / f"numba-opt{os.environ['NUMBA_OPT']}"
    ),
)

# Child processes (the ``nhms`` console script, ``python -c``) import this checkout, as the
# tests themselves do, not an installed copy: an edit is tested without reinstalling, and
# numba's cache, keyed by each source file's path, is shared by the tests and their children
# (after a non-editable ``pip install .`` the children compiled every kernel a second time,
# for the copy in site-packages).
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(Path(__file__).resolve().parent.parent), os.environ.get("PYTHONPATH")) if p
)

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, print_blob=True)
settings.register_profile("ci", parent=settings.get_profile("deterministic"))
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Protocol  # noqa: E402

import pytest  # noqa: E402

# --- scheduling on pytest-xdist workers ------------------------------------------------------
#
# The README's command runs ``-n auto`` with ``--dist loadgroup --no-loadscope-reorder``
# (pyproject's addopts). Every test module is one work unit (an ``xdist_group``; modules that
# set the same ``XDIST_GROUP`` share one), so a module's fixtures (and a group's session
# fixtures) are built once, on one worker, and the units start longest first: a
# worker that goes idle near the end waits for a short module, never for the interrupt or
# calibration tests (greedy longest-first list scheduling). Outside xdist the order is
# pytest's own.

#: CPU seconds of each module (setup + call + teardown of its tests, this process and the
#: child processes it waited for: ``NHMS_TEST_CPU_LOG``, ``pytest -n 2`` at a8d3516 on a
#: shared 2-core machine at load 6-8, 2026-12-23, then the modules this branch changed
#: measured again alone), rounded: only the order matters. A module not listed (under 5 s)
#: counts ``DEFAULT_SECONDS_PER_TEST`` per test; tests/test_lint.py is its cold-cache mypy
#: run (113 s CPU measured on a fresh cache, 83 s once mypy skipped torch: 85 -> 61 s in one
#: comparison; 20 s with a warm .mypy_cache). The white-noise modules scaled by their
#: measured 100 -> 61 s and 15 -> 11 s when validate_residual left the scipy.stats wrappers
#: (2026-12-24); the torch modules, the equal-ARL module and the default-calibration group
#: (test_reproduce, test_reproduce_cache) measured again alone after their changes
#: (2026-12-24, load 3-4). A group of
#: modules (``XDIST_GROUP``) costs the sum of its modules. tests/test_schedule.py checks the
#: names.
MODULE_SECONDS: dict[str, float] = {
    "tests/validation/test_validation_size.py": 71,
    "tests/test_lint.py": 83,
    "tests/experiments/test_reproduce.py": 148,  # holds the six default calibrations
    "tests/experiments/test_reproduce_cache.py": 23,
    "tests/experiments/test_montecarlo_equal_arl.py": 76,
    "tests/cli/test_cli_interrupts.py": 72,
    "tests/nhms_env/envs/test_sb3.py": 9,  # torch on one thread
    "tests/detectors/test_data_calibration.py": 67,
    "tests/experiments/test_montecarlo_cli.py": 60,
    "tests/cli/test_detect_calibrate.py": 56,
    "tests/experiments/test_montecarlo_resume.py": 52,
    "tests/cli/test_cli_edges.py": 48,
    "tests/experiments/test_active.py": 47,
    "tests/detectors/test_calibration_check.py": 44,
    "tests/detectors/test_peers.py": 36,
    "tests/test_kernel_specialisations.py": 32,
    "tests/nhms_env/envs/test_fused_step.py": 31,
    "tests/cli/test_cli_output_safety.py": 30,
    "tests/detectors/test_thresholds.py": 30,
    "tests/nhms_env/envs/test_active_papercuts.py": 28,
    "tests/cli/test_cli.py": 28,
    "tests/experiments/test_montecarlo_plants.py": 28,
    "tests/detectors/test_calibration.py": 25,
    "tests/validation/test_validation_report.py": 22,
    "tests/nhms_env/envs/test_policy_budget.py": 21,
    "tests/nhms_env/test_threads.py": 21,
    "tests/experiments/test_montecarlo.py": 20,
    "tests/validation/test_validation_whiteness.py": 15,
    "tests/test_hypothesis_profile.py": 20,
    "tests/detectors/test_glr_exact.py": 19,
    "tests/nhms_env/test_simulator.py": 18,
    "tests/cli/test_cli_fuzz.py": 18,
    "tests/experiments/test_montecarlo_plugins.py": 14,
    "tests/experiments/test_recordings.py": 14,
    "tests/validation/test_validation_normality.py": 9,
    "tests/nhms_env/envs/test_rl_recipe.py": 6,
    "tests/test_readme.py": 12,  # its compare script no longer calibrates a windowed GLRT
    "tests/test_api_fuzz.py": 11,
    "tests/nhms_env/test_fault_kinds.py": 10,
    "tests/detectors/test_protocol.py": 10,
    "tests/test_lazy_imports.py": 10,
    "tests/nhms_env/envs/test_isolator.py": 7,
    "tests/detectors/test_glrt.py": 7,
    "tests/experiments/test_montecarlo_scoring.py": 7,
    "tests/nhms_env/test_simulator_limits.py": 6,
    "tests/nhms_env/envs/test_diagnoser.py": 6,
    "tests/validation/test_validation_scale.py": 5,
    "tests/validation/test_validation_fast_path.py": 6,
    "tests/detectors/test_metrics.py": 5,
    "tests/detectors/test_calibration_family.py": 5,
    "tests/nhms_env/envs/test_envs.py": 5,
}
DEFAULT_SECONDS_PER_TEST = 0.1


def _module_of(item: pytest.Item) -> str:
    return item.nodeid.split("::", 1)[0]


def group_of(item: pytest.Item) -> str:
    """The item's xdist work unit: its module, or the module's ``XDIST_GROUP`` (modules that
    share a session fixture, such as one Monte Carlo draw, name the same group so that the
    draw is made on one worker, once)."""
    group = getattr(getattr(item, "module", None), "XDIST_GROUP", None)
    return str(group) if group else _module_of(item)


def module_costs(items: list[pytest.Item]) -> dict[str, float]:
    """Estimated seconds of each collected module (the table, else per-test default)."""
    counts: dict[str, int] = {}
    for item in items:
        counts[_module_of(item)] = counts.get(_module_of(item), 0) + 1
    return {m: MODULE_SECONDS.get(m, DEFAULT_SECONDS_PER_TEST * n) for m, n in counts.items()}


def group_costs(items: list[pytest.Item]) -> dict[str, float]:
    """Estimated seconds of each work unit: the sum of its modules' costs."""
    modules = module_costs(items)
    groups: dict[str, float] = {}
    for m, g in {_module_of(item): group_of(item) for item in items}.items():
        groups[g] = groups.get(g, 0.0) + modules[m]
    return groups


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """With ``NHMS_TEST_CPU_LOG=PATH``: each test's CPU seconds (this process and the child
    processes it waited for, setup to teardown) and wall seconds, one line per test appended
    to ``PATH.<worker>`` (CPU time is what a loaded shared machine does not inflate)."""
    path = os.environ.get("NHMS_TEST_CPU_LOG")
    if not path:
        yield
        return
    import resource
    import time

    def cpu() -> float:
        own = time.process_time()
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return own + kids.ru_utime + kids.ru_stime

    c0, w0 = cpu(), time.perf_counter()
    yield
    c1, w1 = cpu(), time.perf_counter()
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with open(f"{path}.{worker}", "a", encoding="utf-8") as log:
        log.write(f"{item.nodeid}\t{c1 - c0:.3f}\t{w1 - w0:.3f}\n")


def _torch_on_one_thread() -> None:
    """torch (the optional rl extra) on one intra-op thread in the test process.

    The suite runs one xdist worker per core, so a second torch thread only contends with
    the other worker; for the tests' small MLPs, OpenMP's spin-waiting then cost 4.5 ms of
    CPU per 64-unit ``Linear`` call against 19 us on one thread (load 3.8, 2 cores,
    2026-12-24), most of tests/nhms_env/envs/test_sb3.py. The tests compare runs made
    under the same setting (seeded reproducibility), never with a count. torch is imported at
    collection (the sb3 modules import stable_baselines3), so setting it before each test
    covers every torch test; nhms itself never changes torch's count (test_threads.py)."""
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def pytest_runtest_setup(item: pytest.Item) -> None:
    _torch_on_one_thread()


_SESSION_START = time.time()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the run if a process compiled kernels for a copy of the code other than this
    checkout (tests/_kernel_caches.py): it tested that copy, not the checkout."""
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller checks
        return
    from _kernel_caches import foreign_caches

    root = Path(__file__).resolve().parent.parent
    found = foreign_caches(Path(os.environ["NUMBA_CACHE_DIR"]), root, _SESSION_START - 1.0)
    if found:
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        msg = (
            f"a child process imported a copy of nhms other than {root} (numba cache "
            f"{', '.join(found)}): a test replaced PYTHONPATH instead of prepending to it"
        )
        if tr is not None:
            tr.write_line(f"\nERROR: {msg}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One xdist group per module (or per ``XDIST_GROUP``); on an xdist worker, the groups
    longest first."""
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group_of(item)))
    if os.environ.get("PYTEST_XDIST_WORKER"):
        cost = group_costs(items)
        first: dict[str, int] = {}
        for i, item in enumerate(items):
            first.setdefault(group_of(item), i)
        # stable: the tests of a module keep pytest's order (its fixture-aware one)
        items.sort(key=lambda item: (-cost[group_of(item)], first[group_of(item)]))


@dataclass(frozen=True)
class CLIRun:
    """One run of the real ``nhms`` console script."""

    returncode: int
    stdout: str
    stderr: str

    def assert_user_error(self, *needles: str) -> None:
        """Exit status 2, exactly one line on stderr naming ``needles``, no traceback."""
        lines = self.stderr.strip().splitlines()
        assert self.returncode == 2, (self.returncode, self.stderr)
        assert len(lines) == 1, self.stderr
        assert "Traceback" not in self.stderr
        for n in needles:
            assert n in lines[0], (n, lines[0])


def _nhms_command() -> list[str]:
    exe = Path(sys.executable).with_name("nhms")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]


class NhmsRunner(Protocol):
    """The type of the ``nhms`` fixture (for annotating tests that take it)."""

    def __call__(self, *args: str, cwd: Path | None = None, timeout: float = 300.0) -> CLIRun: ...


Snapshot = Callable[[Path], dict[str, bytes]]
"""The type of the ``snapshot`` fixture."""


@pytest.fixture(scope="session")
def nhms() -> NhmsRunner:
    """Run ``nhms ARGS`` in a subprocess (the installed entry point), headless; it reads the
    environment at each call (session-scoped so that module fixtures can share one run)."""

    def run(*args: str, cwd: Path | None = None, timeout: float = 300.0) -> CLIRun:
        import os

        env = dict(os.environ, MPLBACKEND="Agg")
        out = subprocess.run(
            [*_nhms_command(), *args],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            check=False,
        )
        return CLIRun(out.returncode, out.stdout, out.stderr)

    return run


def tree_snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> content), to show nothing else changed."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


@pytest.fixture(scope="session")
def snapshot() -> Snapshot:
    """:func:`tree_snapshot` as a fixture."""
    return tree_snapshot
