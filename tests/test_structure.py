"""The layout rules docs/ARCHITECTURE.md states, held to the code: module size, no import cycles
between modules of one package, and the ``plot(*, ax=None)`` convention of result objects."""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("nhms_env", "detectors", "validation")
MAX_LINES = 450


def _modules() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Modules of the same top-level package that ``name`` imports, at any depth of its code."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        for t in targets:
            while t and t not in modules:
                t = t.rpartition(".")[0]
            # a package's __init__ importing its own modules is how it exports them
            if t and t != name and t.split(".")[0] == name.split(".")[0]:
                if not (path.name == "__init__.py" and t.startswith(name + ".")):
                    out.add(t)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), within one package."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def _same_package_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        parent = name.rpartition(".")[0]
        graph[name] = {t for t in _imports(name, path, modules) if t.rpartition(".")[0] == parent}
    return graph


def test_no_package_module_is_over_the_size_limit() -> None:
    long = {
        str(p.relative_to(ROOT)): n
        for p in _modules().values()
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert not long, f"modules over {MAX_LINES} lines (split by concept): {long}"


#: The run-safety layer as docs/ARCHITECTURE.md names its files (section 7, "Measured"): the
#: launcher with the interrupt guard, the output directories, the chunk store, the scheduler
#: probe (the chunk encodings, montecarlo/ and active/_checkpoint.py, are each run's own).
SAFETY_LAYER = {
    "_nhms_launcher.py": "_nhms_launcher.py",
    "experiments/_output.py": "nhms_env/experiments/_output.py",
    "experiments/_checkpoint.py": "nhms_env/experiments/_checkpoint.py",
    "_scheduler.py": "nhms_env/experiments/montecarlo/_scheduler.py",
}


def test_the_safety_layer_is_the_size_the_architecture_doc_states() -> None:
    doc = " ".join((ROOT / "docs" / "ARCHITECTURE.md").read_text().split())
    sizes = {name: len((ROOT / p).read_text().splitlines()) for name, p in SAFETY_LAYER.items()}
    stated = ", ".join(f"`{name}` {n}" for name, n in sizes.items())
    assert f"{sum(sizes.values())} now ({stated})" in doc, (sum(sizes.values()), stated)
    assert f"| {sum(sizes.values())} (goal 500" in doc


def test_no_import_cycle_between_modules_of_one_package() -> None:
    assert _cycles(_same_package_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    """The check above can fail: a two-module and a three-module circle are found."""
    graph = {"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"e"}, "e": {"c"}, "f": {"a"}}
    assert sorted(_cycles(graph)) == [["a", "b"], ["c", "d", "e"]]


def _public_classes_with_plot() -> list[tuple[str, type]]:
    names = []
    for pkg in (
        "nhms_env",
        "nhms_env.envs",
        "nhms_env.experiments",
        "nhms_env.experiments.montecarlo",
        "nhms_env.experiments.active",
        "detectors",
        "detectors.thresholds",
        "detectors.glrt",
        "validation",
    ):
        mod = importlib.import_module(pkg)
        for n in mod.__all__:
            obj = getattr(mod, n)
            if inspect.isclass(obj) and callable(getattr(obj, "plot", None)):
                names.append((f"{pkg}.{n}", obj))
    return names


@pytest.mark.parametrize(("name", "cls"), _public_classes_with_plot())
def test_every_result_plot_takes_ax_by_keyword(name: str, cls: type) -> None:
    """``plot(*, ax=None)``: ``ax`` keyword-only with default None, every other argument
    optional, so ``result.plot()`` and ``result.plot(ax=ax)`` work on every result."""
    params = list(inspect.signature(cls.plot).parameters.values())[1:]  # type: ignore[attr-defined]
    ax = [p for p in params if p.name == "ax"]
    assert ax and ax[0].kind is inspect.Parameter.KEYWORD_ONLY and ax[0].default is None, name
    for p in params:
        assert p.kind is p.VAR_KEYWORD or p.default is not inspect.Parameter.empty, (name, p)


def test_detectors_top_level_is_small_and_specialist_names_still_resolve() -> None:
    """``detectors.__all__`` stays at about 35 names; every specialist name that left it is
    public in its documented submodule and ``detectors.<name>`` still gives the same object."""
    import detectors

    assert len(detectors.__all__) <= 35, len(detectors.__all__)
    specialist = {
        "detectors.adaptive": ("HysteresisAlarm", "adaptive_cusum"),
        "detectors.arl": ("cusum_arl", "arl0_for_false_alarms_per_hour", "false_alarms_per_hour"),
        "detectors.thresholds": ("glrt_threshold", "GLRTThreshold", "pfa_for_threshold"),
        "detectors.calibration": ("calibrate_arl",),
        "detectors.data_calibration": ("ARNoise",),
        "detectors.glrt": ("GLRTScanResult",),
        "detectors.metrics": ("arl_estimate",),
        "detectors.registry": ("unregister_detector",),
        "detectors.testing": (
            "CheckResult",
            "DetectorCheck",
            "DetectorCheckReport",
            "detector_checks",
        ),
    }
    for module_name, names in specialist.items():
        module = importlib.import_module(module_name)
        for n in names:
            assert n not in detectors.__all__, n
            assert n in module.__all__, (module_name, n)
            assert getattr(detectors, n) is getattr(module, n), n
    assert (detectors.__doc__ or "").count("detectors.") >= len(specialist)
