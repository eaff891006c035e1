"""Structural analysis of the NHMS (nhms_env.structural) against the paper's Sec. III."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest

from nhms_env import _structural_models
from nhms_env.structural import (
    CAUSALITIES,
    FAULT_LOCATIONS,
    FAULTS,
    KINDS,
    StructuralReport,
    structural_analysis,
    structural_model,
)

EQ20 = ("s1", "s3", "m1", "m2", "d1")
EQ21 = ("s2", "s4", "m1", "m2", "a1", "a2", "d1")


@pytest.fixture(scope="module")
def reports() -> dict[str, StructuralReport]:
    return {kind: structural_analysis(kind) for kind in KINDS}


def _row(report: StructuralReport, constraints: tuple[str, ...]) -> str:
    matches = [n for n, m in zip(report.mso_names, report.msos, strict=True) if m == constraints]
    assert len(matches) == 1, f"{constraints} is not one MSO of {report.msos}"
    return matches[0]


@pytest.mark.parametrize(
    ("kind", "n_constraints", "n_unknowns", "redundancy"),
    [("dynamic", 14, 12, 2), ("steady_state", 9, 7, 2), ("dynamic_eq16", 14, 11, 3)],
)
def test_redundancy(reports, kind, n_constraints, n_unknowns, redundancy):
    report = reports[kind]
    assert len(report.constraints) == n_constraints
    assert len(report.unknowns) == n_unknowns
    assert report.redundancy == redundancy
    assert report.known == ("y1", "y2", "u1", "u2")


def test_dynamic_unknowns_are_eq16_plus_g(reports):
    eq16 = {"Q_L", "x_v", "F_fric", "z", "zdot", "y", "ydot", "yddot", "p_L", "pLdot", "p"}
    assert set(reports["dynamic_eq16"].unknowns) == eq16
    assert set(reports["dynamic"].unknowns) == eq16 | {"g"}


def test_paper_count_of_three_comes_from_c6_on_ydot_alone(reports):
    # With g known, c6 constrains ẏ by itself and pairs with ẏ = dy1/dt: a spurious residual.
    eq16 = reports["dynamic_eq16"]
    assert ("c6", "m1", "d1") in eq16.msos
    assert all(len(m) > 3 for m in reports["dynamic"].msos)


def test_merging_c5_and_c6_also_gives_redundancy_two():
    model = _structural_models._dynamic_model(merge_c5_c6=True)
    assert (model.ne(), model.nx()) == (13, 11)
    assert model.Redundancy() == 2
    assert len(model.MSO()) == len(structural_analysis("dynamic").msos)


def test_steady_state_msos_contain_the_paper_residuals(reports):
    report = reports["steady_state"]
    assert len(report.msos) == 5
    eq20, eq21 = _row(report, EQ20), _row(report, EQ21)
    assert report.balance_residuals == {"Eq. (20) friction": (eq20,), "Eq. (21) leakage": (eq21,)}
    assert all(("s3" in m) or ("s4" in m) for m in report.msos)


def test_fault_signature_as_stated_by_the_paper(reports):
    report = reports["steady_state"]
    fsm = report.fault_signature
    eq21 = fsm.loc[_row(report, EQ21)]
    eq20 = fsm.loc[_row(report, EQ20)]
    # Eq. (21): leakage, a1, a2, m1, m2; Eq. (20): friction, m1, m2.
    assert eq21.to_dict() == {
        "leakage": 1,
        "friction": 0,
        "position_sensor": 1,
        "pressure_sensor": 1,
        "valve_actuator": 1,
        "supply_actuator": 1,
    }
    assert eq20.to_dict() == {
        "leakage": 0,
        "friction": 1,
        "position_sensor": 1,
        "pressure_sensor": 1,
        "valve_actuator": 0,
        "supply_actuator": 0,
    }


def test_faults_enter_where_documented():
    for kind in KINDS:
        model = structural_model(kind)
        for j, fault in enumerate(FAULTS):
            assert model.f[j] == f"f_{fault}"
            rows = [model.e[i] for i in np.flatnonzero(model.F[:, j])]
            assert rows == [FAULT_LOCATIONS[kind][fault]]


def test_every_fault_is_detectable(reports):
    for report in reports.values():
        assert report.fault_signature.any(axis=0).all()


@pytest.mark.parametrize("kind", KINDS)
def test_passive_isolability(reports, kind):
    report = reports[kind]
    im = report.isolability
    assert list(im.index) == list(FAULTS) == list(im.columns)
    assert (np.diag(im.to_numpy()) == 1).all()
    # x_v and p enter only c1/s2 through a1/a2, and Q_L only c1-c3/s2-s4: leakage, valve and
    # supply faults always share residuals.
    assert report.isolability_classes[0] == ("leakage", "valve_actuator", "supply_actuator")
    expected = {
        (a, b)
        for a in ("leakage", "valve_actuator", "supply_actuator")
        for b in ("leakage", "valve_actuator", "supply_actuator")
        if a != b
    }
    assert set(report.non_isolable) == expected
    assert im.loc["leakage", "friction"] == 0 and im.loc["friction", "leakage"] == 0


@pytest.mark.parametrize("kind", KINDS)
def test_signature_isolability_equals_model_based_isolability(reports, kind):
    model = structural_model(kind)
    for causality in CAUSALITIES:
        expected = model.IsolabilityAnalysis(causality=causality)
        got = structural_analysis(kind, causality=causality).isolability.to_numpy()
        if causality == "mixed":
            np.testing.assert_array_equal(reports[kind].isolability.to_numpy(), expected)
        np.testing.assert_array_equal(got, expected)


def test_dynamic_causality_matters():
    integral = structural_analysis("dynamic", causality="int")
    derivative = structural_analysis("dynamic", causality="der")
    assert ("leakage", "friction") in integral.non_isolable
    assert ("position_sensor", "pressure_sensor") in derivative.non_isolable
    steady = structural_analysis("steady_state", causality="int")
    assert ("leakage", "friction") not in steady.non_isolable


def test_paper_two_residuals_do_not_isolate(reports):
    report = reports["steady_state"]
    im = report.isolability_using([_row(report, EQ20), _row(report, EQ21)])
    for other in ("position_sensor", "pressure_sensor", "valve_actuator", "supply_actuator"):
        assert im.loc["leakage", other] == 1
    assert im.loc["friction", "position_sensor"] == 1
    assert im.loc["friction", "pressure_sensor"] == 1
    assert im.loc["position_sensor", "pressure_sensor"] == 1
    assert im.loc["leakage", "friction"] == 0 and im.loc["friction", "leakage"] == 0


def test_first_order_rewrite_gives_the_same_analysis(capsys):
    paper = structural_model("dynamic")
    first = _structural_models._dynamic_model(first_order=True)
    assert capsys.readouterr().out == ""
    assert first.Redundancy() == paper.Redundancy() == 2

    def sets(model, d1_names):
        out = set()
        for mso in model.MSO():
            names = {model.e[i] for i in mso}
            if names & d1_names:
                names = (names - d1_names) | {"d1"}
            out.add(frozenset(names))
        return out

    assert sets(first, {"d1", "d1_identity"}) == sets(paper, {"d1"})
    for causality in CAUSALITIES:
        np.testing.assert_array_equal(
            first.IsolabilityAnalysis(causality=causality),
            paper.IsolabilityAnalysis(causality=causality),
        )


def test_friction_fault_in_c6_gives_the_same_signature(reports):
    model = _structural_models._dynamic_model(friction_in="c6")
    msos = sorted(sorted(int(i) for i in m) for m in model.MSO())
    msos.sort(key=lambda m: (len(m), m))
    np.testing.assert_array_equal(model.FSM(msos), reports["dynamic"].fault_signature.to_numpy())


def test_quiet_and_no_warnings(capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for kind in KINDS:
            structural_analysis(kind)
    assert capsys.readouterr().out == ""


def test_unexpected_toolbox_output_becomes_a_warning():
    with pytest.warns(RuntimeWarning, match="something else"):
        with _structural_models.quiet_toolbox():
            print(_structural_models._KNOWN_TOOLBOX_OUTPUT)
            print("something else")


@pytest.mark.parametrize("bad", ["Dynamic", "steady", "", None, 3])
def test_bad_kind(bad):
    for func in (structural_model, structural_analysis):
        with pytest.raises(ValueError, match="kind must be one of") as info:
            func(bad)
        for kind in KINDS:
            assert repr(kind) in str(info.value)


def test_bad_causality_and_residuals(reports):
    with pytest.raises(ValueError, match="causality must be one of 'mixed', 'int', 'der'"):
        structural_analysis("dynamic", causality="integral")
    with pytest.raises(ValueError, match="residuals must be"):
        reports["steady_state"].isolability_using(["MSO99"])
    with pytest.raises(ValueError, match="residuals must be"):
        reports["steady_state"].isolability_using([])


def test_report_consistency(reports):
    for report in reports.values():
        im = report.isolability.to_numpy()
        pairs = {(FAULTS[i], FAULTS[j]) for i, j in zip(*np.nonzero(im), strict=True) if i != j}
        assert set(report.non_isolable) == pairs
        flat = [f for group in report.isolability_classes for f in group]
        assert sorted(flat) == sorted(FAULTS)
        frame = report.to_frame()
        assert list(frame.columns) == ["residual", "constraints", *FAULTS]
        assert len(frame) == len(report.msos) == len(report.residual_labels)
        text = report.summary()
        assert f"structural redundancy = {report.redundancy}" in text
        assert f"{len(report.msos)} MSO sets" in text


def test_summary_names_the_paper_residuals(reports):
    text = reports["steady_state"].summary()
    assert "Eq. (20) friction residual" in text
    assert "Eq. (21) leakage residual" in text


def test_plot_headless(reports):
    from matplotlib.figure import Figure

    fig = reports["steady_state"].plot()
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 2
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    assert buffer.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_draws_on_the_callers_axes(reports):
    from matplotlib.figure import Figure

    fig = Figure()
    axes = fig.subplots(1, 2)
    assert reports["dynamic"].plot(ax=axes) is fig
    assert all(a.images for a in axes)
    with pytest.raises(ValueError, match="ax must be a pair of matplotlib Axes"):
        reports["dynamic"].plot(ax=axes[0])
