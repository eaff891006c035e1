"""The detector registry: built-in names, module:Class specs, registration and errors."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

import detectors as det


def test_builtins_are_registered_and_built_with_params() -> None:
    names = det.detector_names()
    for n in ("cusum", "ewma", "glr_cusum", "variance_cusum", "adaptive_glrt", "windowed_glrt"):
        assert n in names
    d = det.make_detector("cusum", h=3.0, k=0.25)
    assert isinstance(d, det.CUSUM) and d.get_params()["h"] == 3.0


def test_module_class_spec_and_registration(monkeypatch: pytest.MonkeyPatch) -> None:
    mod = types.ModuleType("my_dets")

    class Shewhart(det.Detector):
        threshold_param = "h"

        def __init__(self, h: float = 3.0) -> None:
            self.h = h

        def init_state(self) -> None:
            return None

        def process(self, x: np.ndarray, state: None) -> tuple[np.ndarray, np.ndarray]:
            return np.abs(x), np.abs(x) > self.h

    mod.Shewhart = Shewhart  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "my_dets", mod)
    d = det.make_detector("my_dets:Shewhart", h=2.0)
    assert isinstance(d, Shewhart) and d.h == 2.0
    det.register_detector("shewhart", Shewhart)
    try:
        assert "shewhart" in det.detector_names()
        assert det.make_detector("shewhart").h == 3.0
        with pytest.raises(ValueError, match="registered already"):
            det.register_detector("shewhart", Shewhart)
        det.register_detector("shewhart", Shewhart, replace=True)
    finally:
        det.unregister_detector("shewhart")
    assert "shewhart" not in det.detector_names()


@pytest.mark.parametrize(
    ("spec", "params", "needle"),
    [
        ("nope", {}, "unknown detector 'nope'"),
        ("", {}, "non-empty string"),
        ("no_such_module_xyz:Foo", {}, "cannot import module"),
        ("detectors:NoSuch", {}, "has no 'NoSuch'"),
        ("detectors:__doc__", {}, "not a factory"),
        ("_nondet:f", {}, "lacks the detector protocol"),
        ("_nondet:Cls", {}, "lacks the detector protocol"),
        ("detectors:CUSUM", {"bogus": 1}, "does not accept parameters"),
    ],
)
def test_bad_specs_are_value_errors(
    monkeypatch: pytest.MonkeyPatch, spec: str, params: dict, needle: str
) -> None:
    mod = types.ModuleType("_nondet")
    mod.f = lambda: 1.0  # type: ignore[attr-defined]
    mod.Cls = lambda: det.CUSUM  # type: ignore[attr-defined]  # a class, not an instance
    monkeypatch.setitem(sys.modules, "_nondet", mod)
    with pytest.raises(ValueError, match=needle):
        det.make_detector(spec, **params)


def test_register_rejects_bad_names_and_factories() -> None:
    with pytest.raises(ValueError, match="identifier-like"):
        det.register_detector("a:b", det.CUSUM)
    with pytest.raises(ValueError, match="callable"):
        det.register_detector("x", 3)  # type: ignore[arg-type]
