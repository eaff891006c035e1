"""docs/ARCHITECTURE.md lists every public name of every package's ``__all__``."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "ARCHITECTURE.md"
PACKAGES = (
    "detectors",
    "detectors.testing",
    "detectors.peers",
    "validation",
    "nhms_env",
    "nhms_env.envs",
    "nhms_env.experiments",
    "nhms_env.experiments.montecarlo",
    "nhms_env.experiments.active",
)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_is_in_architecture_md(package: str) -> None:
    words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", DOC.read_text(encoding="utf-8")))
    names = getattr(importlib.import_module(package), "__all__", None)
    assert names, f"{package} has no __all__"
    missing = sorted(set(names) - words)
    assert not missing, f"docs/ARCHITECTURE.md does not mention {package}'s {missing}"
