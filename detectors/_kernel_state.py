"""Deep copies of detector states that hold compiled kernels (private).

The scalar and GLR detectors keep their compiled ``update``/``process`` kernels (numba
dispatchers) beside their arrays in the state. ``copy.deepcopy`` copies a dispatcher by
pickling it, about 1 ms each: ``Detector.run`` on a 2-D batch copies the state once per row,
so a 3000-run batch spent seconds pickling kernels. The kernels are immutable, so a copy
shares them and copies the rest.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

__all__ = ["SharesKernels"]


class SharesKernels:
    """Mixin for a state dataclass: ``deepcopy`` shares its callable fields (the kernels)
    and deep-copies the others (arrays, parameters)."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        values = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            values[f.name] = v if callable(v) else copy.deepcopy(v, memo)
        return type(self)(**values)
