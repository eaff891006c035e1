"""Plain-text summaries of the validation results."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ._views import NormalityView, ReportView, WhitenessView


def _verdict(ok: bool, yes: str, no: str) -> str:
    return yes if ok else no


def whiteness_lines(w: WhitenessView) -> list[str]:
    """Verdict, Ljung-Box, cumulative periodogram, ACF and PSD lines of a whiteness result."""
    lb = w.ljung_box.loc[w.ljung_box_lag]
    cp = w.cumulative_periodogram
    return [
        f"Whiteness: {_verdict(w.is_white, 'WHITE', 'NOT WHITE')} "
        f"(Simes p = {w.pvalue:.3g}, alpha = {w.alpha:g})",
        f"  {'Ljung-Box, lags 1..' + str(w.ljung_box_lag):<28}Q = {lb['lb_stat']:<12.5g}"
        f"p = {lb['lb_pvalue']:.3g}",
        f"  {'Cumulative periodogram KS':<28}D = {cp.statistic:<12.5g}p = {cp.pvalue:.3g}",
        f"  ACF: {100 * w.acf_fraction_outside:.1f} % of lags 1..{w.acf.size - 1} outside "
        f"+/-{w.band:.3g} (expected {100 * w.alpha:g} %)",
        f"  Spectral flatness (Welch, {w.psd.nperseg}-sample Hann segments): {w.psd.flatness:.3f}",
    ]


def normality_lines(z: NormalityView, *, estimates: bool = True) -> list[str]:
    """Verdict, one line per test, moments (and mean and sigma) of a normality result."""
    lines = [
        f"Normality: {_verdict(z.is_normal, 'NORMAL', 'NOT NORMAL')} "
        f"(Simes p = {z.pvalue:.3g}, alpha = {z.alpha:g})"
    ]
    for test, row in z.table.iterrows():
        lines.append(f"  {test!s:<28}T = {row['statistic']:<12.5g}p = {row['pvalue']:.3g}")
    lines.append(f"  skewness = {z.skewness:.3g}, excess kurtosis = {z.excess_kurtosis:.3g}")
    if estimates:
        lines += [
            f"  mean  = {z.mean}; zero-mean t-test p = {z.mean_pvalue:.3g}",
            f"  sigma = {z.sigma}",
        ]
    return lines


def report_summary(r: ReportView) -> str:
    """The text summary of :meth:`validation.ResidualReport.summary`."""
    z = r.normality
    lines = [
        f"Residual {r.name!r}: N = {r.n} samples at fs = {r.fs:g} Hz "
        f"({r.n / r.fs:g} s); {r.n_omitted} non-finite sample(s) omitted",
        f"  mean  = {r.mean}; zero-mean t-test p = {z.mean_pvalue:.3g}",
        f"  sigma = {r.sigma}",
        f"White Gaussian noise: {_verdict(r.is_white_gaussian, 'YES', 'NO')} "
        f"(Bonferroni p = {r.pvalue:.3g} of the two verdicts below, alpha = {r.alpha:g})",
        *whiteness_lines(r.whiteness),
        *normality_lines(z, estimates=False),
    ]
    return "\n".join(lines)
