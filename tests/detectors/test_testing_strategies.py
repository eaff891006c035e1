"""detectors.testing.signals: the drawn jumps lie in the requested range, and bad ranges are
named (signals(min_jump=20) used to fail inside hypothesis: its upper end was fixed at 10)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given

from detectors.testing import ChangeSignal, signals


@given(signals(changes="mean", max_changes=2, min_jump=20.0, max_jump=50.0))
def test_mean_jumps_lie_in_the_requested_range(sig: ChangeSignal) -> None:
    for i in range(len(sig.change_points)):
        jump = abs(sig.means[i + 1] - sig.means[i]) / sig.stds[i]
        assert 20.0 * (1 - 1e-9) <= jump <= 50.0 * (1 + 1e-9)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"min_jump": 20.0}, "min_jump <= max_jump"),
        ({"min_jump": -1.0}, "0 <= min_jump"),
        ({"max_jump": math.inf}, "finite"),
        ({"min_jump": math.nan}, "min_jump=nan"),
    ],
)
def test_bad_jump_ranges_are_named(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        signals(**kw)
