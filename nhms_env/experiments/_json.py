"""JSON results files: standard JSON, with the non-finite numbers it has no literal for."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

__all__ = ["write_json"]


def _json_safe(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):  # numpy scalars and arrays
        return _json_safe(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON: NaN as ``null``, infinities as ``"inf"``/``"-inf"``."""
    path.write_text(json.dumps(_json_safe(data), indent=2, allow_nan=False) + "\n")
