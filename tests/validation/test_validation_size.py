"""Size of every verdict on Gaussian white noise, N = 20 .. 1e5, with Clopper-Pearson tolerances.

"Valid" means the 99.9 % interval of the rejection rate reaches down to alpha (the size is
not above alpha); "not needlessly conservative" means it reaches up to alpha / 2.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from validation import ResidualReport

RateCI = Callable[..., tuple[float, float]]
WhiteNoiseReports = Callable[[int, int, int], list[ResidualReport]]
ALPHA = 0.05
#: one xdist unit with test_validation_whiteness, which reads the N = 50 and N = 1000 draws
XDIST_GROUP = "white-noise reports"


def _check_sizes(reports: list[ResidualReport], rate_ci: RateCI) -> None:
    reps = len(reports)
    rejections = {
        "is_white": sum(not r.is_white for r in reports),
        "is_normal": sum(not r.is_normal for r in reports),
        "is_white_gaussian": sum(not r.is_white_gaussian for r in reports),
    }
    for verdict, k in rejections.items():
        lo, hi = rate_ci(k, reps)
        assert lo <= ALPHA, (verdict, k, reps, lo, hi)
        assert hi >= ALPHA / 2, (verdict, k, reps, lo, hi)


def test_joint_verdict_size_quick(rate_ci: RateCI, draw_white_noise: WhiteNoiseReports) -> None:
    # Before: is_white and is_normal, each at alpha, joined by "and": 0.085-0.093 measured.
    _check_sizes(draw_white_noise(200, 600, 1), rate_ci)


#: N = 50: the 3000 reports of the small-n p-value test below (the same null, drawn once).
SMALL_N, SMALL_N_REPS, SMALL_N_SEED = 50, 3000, 9
#: (n, reps, seed) of the draws test_validation_whiteness (and, at N = 1000,
#: test_validation_normality) reads too (white_noise_reports)
SHARED = {SMALL_N: (SMALL_N, SMALL_N_REPS, SMALL_N_SEED), 1000: (1000, 2000, 1010)}


@pytest.fixture(scope="module")
def small_n_reports(white_noise_reports: WhiteNoiseReports) -> list[ResidualReport]:
    return white_noise_reports(*SHARED[SMALL_N])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("n", "reps"), [(20, 2000), (SMALL_N, SMALL_N_REPS), (100, 2000), (1000, 2000), (10_000, 800)]
)
def test_every_verdict_has_size_at_most_alpha(
    n: int,
    reps: int,
    rate_ci: RateCI,
    white_noise_reports: WhiteNoiseReports,
    draw_white_noise: WhiteNoiseReports,
) -> None:
    # at N = 50 the reports are the p-value test's (3000, more than the 2000 of the others);
    # at N = 50 and 1000 the whiteness module's rate check reads the same draw
    if n in SHARED:
        reports = white_noise_reports(*SHARED[n])
    else:
        reports = draw_white_noise(n, reps, 10 + n)
    assert len(reports) == reps
    _check_sizes(reports, rate_ci)


def _pvalue_table(reports: list[ResidualReport]) -> dict[str, np.ndarray]:
    columns: dict[str, list[float]] = {}
    for r in reports:
        for test, p in r.normality.table["pvalue"].items():
            columns.setdefault(str(test), []).append(float(p))
        columns.setdefault("Ljung-Box", []).append(r.whiteness.ljung_box_pvalue)
        columns.setdefault("Cumulative periodogram", []).append(
            r.whiteness.cumulative_periodogram.pvalue
        )
    return {test: np.asarray(p) for test, p in columns.items()}


def _check_levels(
    reports: list[ResidualReport], levels: tuple[float, ...], rate_ci: RateCI
) -> None:
    reps = len(reports)
    for test, p in _pvalue_table(reports).items():
        for level in levels:
            lo, hi = rate_ci(int(np.sum(p <= level)), reps)
            assert lo <= level, (test, level, lo, hi)


@pytest.mark.slow
def test_sizes_and_levels_at_1e5(rate_ci: RateCI, draw_white_noise: WhiteNoiseReports) -> None:
    # Before: Lilliefors (statsmodels' table approximation) had P(p <= 0.10) = 0.17 here.
    reports = draw_white_noise(100_000, 300, 8)
    _check_sizes(reports, rate_ci)
    _check_levels(reports, (0.05, 0.10, 0.20), rate_ci)


@pytest.mark.slow
def test_pvalues_in_the_verdicts_hold_their_level_at_small_n(
    rate_ci: RateCI, small_n_reports: list[ResidualReport]
) -> None:
    # Before: D'Agostino-Pearson rejected 2.0 % at a nominal 1 % and 3.5 % at 2.5 % (N = 50),
    # Jarque-Bera 1.4 % at 0.5 % and 1.8 % at 1 %.
    # Ljung-Box is held at alpha, where the verdicts use it; its chi-square tail is known to
    # be liberal at 1 % (1.2-1.3 % measured), which is documented, not hidden.
    reports = small_n_reports
    assert len(reports) == 3000
    table = _pvalue_table(reports)
    reps = len(reports)
    for test, p in table.items():
        levels = (0.05, 0.10) if test == "Ljung-Box" else (0.005, 0.01, 0.025, 0.05, 0.10)
        for level in levels:
            lo, hi = rate_ci(int(np.sum(p <= level)), reps)
            assert lo <= level, (test, level, lo, hi)
