"""JSON results files: standard JSON, with the non-finite numbers it has no literal for, and
read back only if they are what nhms writes (the manifests and checkpoints, docs/safety.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

__all__ = ["read_json", "write_json"]

_LIMIT = 16 << 20  # bytes: the largest JSON file nhms reads back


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


def read_json(path: Path, label: str) -> Any:
    """A JSON file nhms wrote; anything else (over 16 MiB, a key twice, NaN, nested beyond the
    recursion limit, not UTF-8, unreadable) is a ValueError naming ``label``."""

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        if len(d := dict(items)) < len(items):
            raise ValueError("a key appears twice")
        return d

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    try:
        with open(path, "rb") as f:
            text = f.read(_LIMIT + 1)
        if len(text) > _LIMIT:
            raise ValueError("larger than 16 MiB")
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except (OSError, ValueError, RecursionError) as exc:
        why = " ".join(str(exc).split())[:120]
        raise ValueError(f"{label} has an unreadable or foreign {path.name} ({why})") from None
