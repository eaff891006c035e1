"""The command-line arguments of ``nhms validate`` and ``nhms detect`` that need no data: the
documented column names and ``--columns`` renames, and the calibration request. Standard
library only, so that the CLI refuses a bad one before it loads pandas and numba (~1 s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = [
    "CALIBRATE_FOR",
    "COLUMNS",
    "check_calibration_request",
    "parse_column_map",
    "parse_stretch",
]

#: Which detectors of ``nhms detect`` a calibration applies to.
CALIBRATE_FOR = ("both", "adaptive", "fixed")
#: The documented column names of a recording.
COLUMNS = ("time", "position", "pressure", "valve", "supply")

_TARGETS = (*COLUMNS, "fault_active", "residual")


def _split_unquoted(text: str, sep: str, where: str) -> list[str]:
    """Split at ``sep`` outside double quotes (quotes are kept for :func:`_unquote`)."""
    parts: list[str] = []
    cur: list[str] = []
    quoted = False
    for ch in text:
        if ch == '"':
            quoted = not quoted
        if ch == sep and not quoted:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    if quoted:
        raise ValueError(f"--columns {where!r} has an unterminated double quote")
    parts.append("".join(cur))
    return parts


def _unquote(token: str, where: str) -> str:
    t = token.strip()
    if not t.startswith('"'):
        if '"' in t:
            raise ValueError(f'--columns {where!r}: quote the whole name, as in "my name"=new')
        return t
    if len(t) < 2 or not t.endswith('"') or '"' in t[1:-1].replace('""', ""):
        raise ValueError(f'--columns {where!r}: quote the whole name, as in "my name"=new')
    return t[1:-1].replace('""', '"')


def parse_column_map(items: Sequence[str] | None) -> dict[str, str]:
    """Parse ``--columns`` values into ``{name in the file: documented name}``.

    Each item holds one or more comma-separated ``OLD=NEW`` pairs. ``NEW`` must be a documented
    name (:data:`COLUMNS`, ``fault_active`` or ``residual``). ``OLD`` is the column's name as
    the file spells it; spaces around an unquoted name are dropped, and a name in double quotes
    is kept exactly, spaces, commas and ``=`` included (``""`` inside quotes is one quote):
    ``--columns '"Pressure, load [bar]"=pressure'``.

    Raises
    ------
    ValueError
        A pair without ``=``, an empty or unterminated name, an undocumented ``NEW``, one file
        column mapped twice, or two file columns mapped to the same name.
    """
    out: dict[str, str] = {}
    for it in items or ():
        for part in _split_unquoted(it, ",", it):
            if not part.strip():
                continue
            pieces = _split_unquoted(part, "=", part)
            if len(pieces) != 2:
                raise ValueError(
                    f"--columns expects OLD=NEW pairs, got {part.strip()!r} (double-quote a name "
                    'that holds "=" or ",")'
                )
            old, new = (_unquote(x, part) for x in pieces)
            if not old:
                raise ValueError(f"--columns {part.strip()!r}: the file's column name is empty")
            if new not in _TARGETS:
                raise ValueError(
                    f"--columns {part.strip()!r}: the new name must be one of {_TARGETS}"
                )
            if old in out and out[old] != new:
                raise ValueError(f"--columns maps the column {old!r} twice ({out[old]}, {new})")
            if new in out.values() and out.get(old) != new:
                first = next(k for k, v in out.items() if v == new)
                raise ValueError(
                    f"--columns maps both {first!r} and {old!r} to {new!r}; a name can be given "
                    "to one column only"
                )
            out[old] = new
    return out


def parse_stretch(text: Any) -> tuple[float, float]:
    """``"START:END"`` (or a pair of numbers) as ``(start, end)`` seconds, ``end > start``.

    Raises
    ------
    ValueError
        Not two finite numbers separated by one ``:``, or ``END <= START``.
    """
    if isinstance(text, str):
        parts = text.split(":")
        if len(parts) != 2:
            raise ValueError(
                f"--calibrate expects START:END in seconds of the recording, got {text!r}"
            )
        try:
            start, end = (float(p) for p in parts)
        except ValueError:
            raise ValueError(
                f"--calibrate expects START:END as two numbers of seconds, got {text!r}"
            ) from None
    else:
        try:
            start, end = (float(v) for v in text)
        except (TypeError, ValueError):
            raise ValueError(
                f"calibrate must be 'START:END' or a (start, end) pair of seconds, got {text!r}"
            ) from None
    if not (math.isfinite(start) and math.isfinite(end)):
        raise ValueError(f"--calibrate START:END must be finite seconds, got {text!r}")
    if not end > start:
        raise ValueError(f"--calibrate END must be after START, got {start:g}:{end:g}")
    return start, end


def check_calibration_request(
    calibrate: Any, arl0: Any, calibrate_for: str, threshold: Any, h1: Any
) -> tuple[float, float] | None:
    """The stretch, after the checks that need no data: the options come together and do not
    contradict an explicit threshold."""
    if calibrate is None and arl0 is None:
        return None
    if calibrate is None:
        raise ValueError("--arl0 needs --calibrate START:END (the fault-free stretch to use)")
    if arl0 is None:
        raise ValueError("--calibrate needs --arl0 SECONDS (the in-control ARL0 to calibrate to)")
    if calibrate_for not in CALIBRATE_FOR:
        raise ValueError(f"--calibrate-for must be one of {CALIBRATE_FOR}, got {calibrate_for!r}")
    if threshold is not None and calibrate_for in ("both", "fixed"):
        raise ValueError(
            "--threshold cannot be given with --calibrate, which sets it (use --calibrate-for "
            "adaptive to calibrate only h1)"
        )
    if h1 is not None and calibrate_for in ("both", "adaptive"):
        raise ValueError(
            "--h1 cannot be given with --calibrate, which sets it (use --calibrate-for fixed "
            "to calibrate only the fixed threshold)"
        )
    return parse_stretch(calibrate)
