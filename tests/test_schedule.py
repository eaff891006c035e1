"""The suite's xdist schedule (tests/conftest.py): one work unit per module, longest first."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def conftest(pytestconfig: pytest.Config) -> ModuleType:
    """The root conftest as pytest loaded it (importing it again would run it twice)."""
    path = ROOT / "tests" / "conftest.py"
    for plugin in pytestconfig.pluginmanager.get_plugins():
        if isinstance(plugin, ModuleType) and Path(plugin.__file__ or "") == path:
            return plugin
    raise AssertionError("tests/conftest.py is not loaded")


@dataclass
class _Item:
    nodeid: str
    module: ModuleType | None = None


def test_every_timed_module_exists(conftest: ModuleType) -> None:
    # a renamed or deleted module would silently fall back to the per-test default
    table = conftest.MODULE_SECONDS
    assert len(table) >= 10
    missing = [m for m in table if not (ROOT / m).is_file()]
    assert not missing, missing
    assert all(s > 0 for s in table.values())


def test_module_costs_use_the_table_else_the_per_test_default(conftest: ModuleType) -> None:
    timed = next(iter(conftest.MODULE_SECONDS))
    items = [
        _Item(f"{timed}::a"),
        _Item(f"{timed}::b[1]"),
        *(_Item(f"x.py::t{i}") for i in range(3)),
    ]
    cost = conftest.module_costs(items)
    assert cost == {
        timed: conftest.MODULE_SECONDS[timed],
        "x.py": 3 * conftest.DEFAULT_SECONDS_PER_TEST,
    }


def test_modules_naming_one_xdist_group_are_one_unit_costing_their_sum(
    conftest: ModuleType,
) -> None:
    a, b = list(conftest.MODULE_SECONDS)[:2]
    shared = ModuleType("shared")
    shared.XDIST_GROUP = "g"  # type: ignore[attr-defined]
    items = [_Item(f"{a}::t", shared), _Item(f"{b}::t", shared), _Item("x.py::t")]
    assert [conftest.group_of(i) for i in items] == ["g", "g", "x.py"]
    assert conftest.group_costs(items) == {
        "g": conftest.MODULE_SECONDS[a] + conftest.MODULE_SECONDS[b],
        "x.py": conftest.DEFAULT_SECONDS_PER_TEST,
    }


#: modules that read one session fixture's draw, so must be one xdist unit (else each
#: worker that runs one of them draws it again)
SHARED_UNITS = {
    # test_validation_whiteness and _normality read test_validation_size's draws
    # (white_noise_reports)
    "white noise": (
        "validation/test_validation_size.py",
        "validation/test_validation_whiteness.py",
        "validation/test_validation_normality.py",
    ),
    # the six default-run calibrations (tests/experiments/conftest.py)
    "default calibrations": (
        "experiments/test_reproduce.py",
        "experiments/test_reproduce_cache.py",
    ),
}


@pytest.mark.parametrize("modules", SHARED_UNITS.values(), ids=list(SHARED_UNITS))
def test_modules_sharing_a_draw_are_one_unit(modules: tuple[str, ...]) -> None:
    groups = []
    for name in modules:
        text = (ROOT / "tests" / name).read_text()
        line = next(ln for ln in text.splitlines() if ln.startswith("XDIST_GROUP = "))
        groups.append(line)
    assert len(set(groups)) == 1, groups


def test_collected_items_are_grouped_by_module(request: pytest.FixtureRequest) -> None:
    marks = [m.args for m in request.node.iter_markers("xdist_group")]
    assert marks == [("tests/test_schedule.py",)]


def test_the_readme_and_ci_command_schedule_with_loadgroup() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]
    opts = config["ini_options"]["addopts"]
    assert "--dist=loadgroup" in opts and "--no-loadscope-reorder" in opts
    command = 'pip install ".[test]" && python -m pytest -n auto'
    assert command in (ROOT / "README.md").read_text()
    assert command in (ROOT / ".ci" / "run").read_text()
