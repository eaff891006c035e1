"""The report: verdicts, summary, table, figures (headless), 2-D collections, no warnings."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import warnings
from typing import Any, cast

import numpy as np
import pandas as pd
import pytest
import scipy.signal

from validation import ResidualReport, ResidualReports, validate_residual


def report_of(x: object, **kwargs: object) -> ResidualReport:
    report = validate_residual(x, **kwargs)  # type: ignore[arg-type]
    assert isinstance(report, ResidualReport)
    return report


@pytest.fixture(scope="module")
def white() -> ResidualReport:
    rng = np.random.default_rng(0)
    return report_of(1.2 + 0.0963 * rng.standard_normal(4000), fs=1000.0, name="r_leak")


@pytest.fixture(scope="module")
def coloured() -> ResidualReport:
    rng = np.random.default_rng(1)
    e = rng.standard_t(3, 6000)
    return report_of(scipy.signal.lfilter([1.0], [1.0, -0.4], e), fs=500.0)


def test_report_fields(white: ResidualReport, coloured: ResidualReport) -> None:
    assert white.is_white and white.is_normal and white.is_white_gaussian
    assert not coloured.is_white and not coloured.is_normal
    assert white.n == 4000 and white.fs == 1000.0 and white.name == "r_leak"
    assert white.mean is white.normality.mean
    assert white.sigma.low < 0.0963 < white.sigma.high
    assert white.mean.low < 1.2 < white.mean.high
    assert white.alpha == 0.05


def test_summary(white: ResidualReport, coloured: ResidualReport) -> None:
    text = white.summary()
    assert "'r_leak'" in text and "N = 4000" in text and "fs = 1000 Hz" in text
    assert "Whiteness: WHITE" in text and "Normality: NORMAL" in text
    for test in ("Ljung-Box", "Cumulative periodogram", "Shapiro-Wilk", "Anderson-Darling"):
        assert test in text
    assert "White Gaussian noise: YES" in text and "NO" in coloured.summary()
    assert "NOT WHITE" in coloured.summary() and "NOT NORMAL" in coloured.summary()


def test_to_frame(white: ResidualReport) -> None:
    frame = white.to_frame()
    assert list(frame.columns) == ["family", "statistic", "pvalue", "reject"]
    assert frame.index.is_unique
    assert set(frame["family"]) == {"whiteness", "normality", "white Gaussian"}
    assert frame.loc["Bonferroni combination (white Gaussian)", "pvalue"] == white.pvalue
    assert frame.loc["Simes combination (whiteness)", "pvalue"] == white.whiteness.pvalue
    assert frame.loc["Simes combination (normality)", "pvalue"] == white.normality.pvalue
    shapiro = white.normality.table["pvalue"].to_dict()["Shapiro-Wilk"]
    assert frame["pvalue"].to_dict()["Shapiro-Wilk"] == shapiro


def _png_bytes(fig: object) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=40)  # type: ignore[attr-defined]
    return buf.getvalue()


def test_report_plot_builds(white: ResidualReport) -> None:
    from matplotlib.figure import Figure

    fig = white.plot()
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 6
    titles = " ".join(ax.get_title() for ax in fig.axes)
    for panel in ("Time record", "Histogram", "Q-Q", "Power spectral density", "ACF", "Cumulative"):
        assert panel in titles
    assert _png_bytes(fig).startswith(b"\x89PNG")


def test_whiteness_plot_and_long_records_build() -> None:
    rng = np.random.default_rng(2)
    report = report_of(rng.standard_normal(200_000), fs=1000.0)
    fig = report.plot()
    assert _png_bytes(fig).startswith(b"\x89PNG")
    wfig = report.whiteness.plot()
    assert len(wfig.axes) == 3
    assert _png_bytes(wfig).startswith(b"\x89PNG")


def test_headless_lazy_and_independent_of_nhms_env() -> None:
    code = (
        "import sys, numpy as np, validation\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported eagerly'\n"
        "r = validation.validate_residual(np.random.default_rng(0).standard_normal(500))\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported without plot()'\n"
        "fig = r.plot(); fig.savefig(__import__('io').BytesIO(), format='png')\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
        "assert not any(m == 'nhms_env' or m.startswith('nhms_env.') for m in sys.modules)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND")}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("n", [20, 1000, 6000])
def test_no_warnings(n: int) -> None:
    rng = np.random.default_rng(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = report_of(rng.standard_normal(n) * 1e-3 + 40.0, fs=1000.0)
        report.summary()
        report.to_frame()
        _png_bytes(report.plot())


def test_two_dimensional_reports() -> None:
    rng = np.random.default_rng(3)
    frame = pd.DataFrame(
        {
            "leakage": rng.standard_normal(3000),
            "friction": scipy.signal.lfilter([1.0], [1.0, -0.5], rng.standard_normal(3000)),
        }
    )
    reports = validate_residual(frame, fs=1000.0)
    assert isinstance(reports, ResidualReports)
    assert len(reports) == 2 and reports.names == ["leakage", "friction"]
    np.testing.assert_array_equal(reports.is_white, [True, False])
    assert reports["friction"] is reports[1]
    table = reports.to_frame()
    assert table.index.tolist() == ["leakage", "friction"]
    assert table.loc["friction", "whiteness_pvalue"] == reports[1].whiteness.pvalue
    alone = report_of(frame["friction"].to_numpy(), fs=1000.0)
    assert alone.whiteness.pvalue == reports[1].whiteness.pvalue
    assert alone.normality.pvalue == reports[1].normality.pvalue
    assert "'leakage'" in reports.summary() and "'friction'" in reports.summary()
    assert len(reports.plot("leakage").axes) == 6
    with pytest.raises(KeyError, match="no residual named 'pressure'"):
        reports["pressure"]


def test_series_name_labels_the_report() -> None:
    rng = np.random.default_rng(4)
    report = report_of(pd.Series(rng.standard_normal(100), name="r1"))
    assert report.name == "r1"


def test_same_input_same_report() -> None:
    x = np.random.default_rng(5).standard_normal(2000)
    a, b = report_of(x), report_of(x.copy())
    pd.testing.assert_frame_equal(a.to_frame(), b.to_frame())
    assert a.summary() == b.summary()


def test_every_result_has_summary_frame_and_plot(white: ResidualReport) -> None:
    from matplotlib.figure import Figure

    results: list[Any] = [  # the result classes share no base class
        white,
        white.whiteness,
        white.normality,
        white.whiteness.psd,
        white.whiteness.cumulative_periodogram,
    ]
    for result in results:
        assert isinstance(result.summary(), str) and result.summary()
        assert isinstance(result.to_frame(), pd.DataFrame)
        fig = result.plot()
        assert isinstance(fig, Figure)
        assert _png_bytes(fig).startswith(b"\x89PNG")
    assert "NORMAL" in white.normality.summary() and "WHITE" in white.whiteness.summary()
    assert len(white.normality.plot().axes) == 2


def test_plot_into_given_axes_figures_and_subfigures(white: ResidualReport) -> None:
    from matplotlib.figure import Figure

    # One-panel results draw on the Axes given.
    fig = Figure()
    ax = fig.subplots()
    assert white.whiteness.psd.plot(ax=ax) is fig and ax.get_title()
    assert white.whiteness.cumulative_periodogram.plot(ax=ax) is fig
    # Multi-panel results draw on as many Axes, into a Figure, or into a SubFigure.
    fig = Figure()
    axes = fig.subplots(2, 3)
    assert white.plot(ax=axes) is fig and all(a.get_title() for a in axes.ravel())
    assert fig.get_suptitle() == ""  # the caller's figure keeps its own title
    fig = Figure()
    panels = fig.subfigures(1, 2)
    assert isinstance(panels, np.ndarray)  # the stubs allow one SubFigure
    left, right = panels
    assert white.whiteness.plot(ax=left) is fig and len(left.axes) == 3
    assert white.normality.plot(ax=right) is fig and len(right.axes) == 2
    assert "Whiteness" in left.get_suptitle()
    fig = Figure()
    assert white.plot(ax=fig) is fig and len(fig.axes) == 6


def test_plot_refuses_the_wrong_axes(white: ResidualReport) -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    one = fig.subplots()
    with pytest.raises(ValueError, match=r"6 panels, which one Axes cannot hold.*subplots\(2, 3\)"):
        white.plot(ax=cast(Any, one))
    with pytest.raises(ValueError, match=r"3 matplotlib Axes for the 3 panels, got 2"):
        white.whiteness.plot(ax=Figure().subplots(1, 2))
    with pytest.raises(ValueError, match=r"ax must be a matplotlib Axes or None"):
        white.whiteness.psd.plot(ax=fig)  # type: ignore[arg-type]


def test_collection_plot_takes_ax_and_has_the_joint_verdict() -> None:
    from matplotlib.figure import Figure

    rng = np.random.default_rng(9)
    reports = validate_residual(rng.standard_normal((500, 2)))
    assert isinstance(reports, ResidualReports)
    fig = Figure()
    assert reports.plot(1, ax=fig) is fig
    table = reports.to_frame()
    assert {"pvalue", "is_white_gaussian"} <= set(table.columns)
    np.testing.assert_array_equal(table["is_white_gaussian"], reports.is_white_gaussian)
